"""The registry of swing-up laws and their compiled dispatch.

:data:`SWING_LAWS` is the one list of swing-up laws: adding a law is one module (see
:mod:`furuta.control.law`) and one line here.  The supervisor stores a law's position in this
tuple in the packed controller, and :func:`swing_voltage` calls the law at that position; the
loop over the laws is unrolled at compile time, so the dispatch costs one comparison per law.

Laws from other packages can be added without editing this file, through the entry-point group
``furuta.controllers`` (or, for a quick experiment, the environment variable
``FURUTA_CONTROLLER_PLUGINS=module:Class,...``); they are read once, when this module is first
imported, and the compiled-code cache is keyed on their sources too (:mod:`furuta._jit`).

A law with memory (:meth:`furuta.control.law.SwingLaw.compiled_with_state`) is dispatched by a
second unrolled loop that passes it the time, its state and its table; the same packed code
numbers both kinds.  The state carried for the laws is as long as the largest state of a
registered law (:data:`STATE_SLOTS`), so with the built-in laws alone the controller state and
the packed controller are those of a registry without memory.
"""

from __future__ import annotations

from numba import literal_unroll, njit

from furuta._jit import JIT_INLINE, JIT_INLINE_NORC, controller_plugins
from furuta.control.astrom import AstromFuruta
from furuta.control.constant import Constant
from furuta.control.external import PythonLaw
from furuta.control.law import SwingLaw
from furuta.control.quanser import QuanserEnergy
from furuta.control.simurlacra import SimuRLacraEnergy
from furuta.control.tecs import TECS
from furuta.control.tecs_energy import TECSEnergy
from furuta.control.tracking import TrajLQRLaw

#: every swing-up law, in the order of their packed codes (Constant must stay first: code 0 is
#: the zero voltage of a balance-only controller)
SWING_LAWS: tuple[type[SwingLaw], ...] = (
    Constant,
    TECS,
    AstromFuruta,
    QuanserEnergy,
    TECSEnergy,
    SimuRLacraEnergy,
    TrajLQRLaw,
    PythonLaw,
) + controller_plugins()

_PLAIN = tuple(law for law in SWING_LAWS if not law.stateful())
_WITH_STATE = tuple(law for law in SWING_LAWS if law.stateful())
_VOLTAGES = tuple(law.compiled_voltage for law in _PLAIN)
_VOLTAGE_CODES = tuple(SWING_LAWS.index(law) for law in _PLAIN)
_STEPS = tuple(law.compiled_step for law in _WITH_STATE)
_STEP_CODES = tuple(SWING_LAWS.index(law) for law in _WITH_STATE)

#: the laws that balance the pendulum themselves, and their compiled "am I balancing" test of
#: their state (the supervisor records the mode ``balance`` while it holds)
_OWNERS = tuple(law for law in _WITH_STATE if getattr(law, "owns_balance", False))
_BALANCING = tuple(law.compiled_balancing for law in _OWNERS)
_OWN_CODES = tuple(SWING_LAWS.index(law) for law in _OWNERS)

#: the packed code of a Python controller's law (:class:`~furuta.control.external.PythonLaw`):
#: engines that cannot call Python refuse it
PYTHON_CODE = SWING_LAWS.index(PythonLaw)

#: the packed codes of the laws with memory
STEP_CODES = frozenset(_STEP_CODES)

#: the packed codes of the laws that read a table (an engine must be given their tables)
TABLE_CODES = frozenset(SWING_LAWS.index(law) for law in _WITH_STATE if law.reads_table())

#: slots of the law state that the supervisor carries: the largest state of a registered law
#: (0 with the built-in laws, which keep none)
STATE_SLOTS = max((law.state.size for law in _WITH_STATE if law.state is not None), default=0)


def law_code(law: SwingLaw | type[SwingLaw]) -> int:
    """The packed code of a law (its position in :data:`SWING_LAWS`)."""
    cls = law if isinstance(law, type) else type(law)
    try:
        return SWING_LAWS.index(cls)
    except ValueError:
        raise TypeError(f"{cls.__name__} is not a registered swing-up law") from None


def law_named(name: str) -> type[SwingLaw] | None:
    """The registered law whose ``--controller`` name is ``name``, or None."""
    for law in SWING_LAWS:
        if law.name and law.name == name:
            return law
    return None


@njit(**JIT_INLINE)
def _plain_voltage(code, y, g, pm):
    v = 0.0
    i = 0
    for law in literal_unroll(_VOLTAGES):
        if code == _VOLTAGE_CODES[i]:
            v = law(y, g, pm)
        i += 1
    return v


# The laws with memory are a second unrolled loop; without any (the built-in registry) the
# dispatch is the stateless one alone.  Without reference counting: the table is an array, and
# counting its references would cost two atomic operations per sample (docs/startup.md).
if _STEPS:
    @njit(**JIT_INLINE_NORC)
    def swing_voltage(code, t, y, g, pm, z, tab):
        """Voltage of the swing-up law with packed ``code``, gains ``g``, model ``pm``, state
        ``z`` and table ``tab`` at time ``t``: ``(volts, new state)``.  ``tab = None`` says
        that no law with memory runs: the function is then compiled without them (numba prunes
        the branch on the argument's type), and the kernels of the laws without memory keep
        their size and speed."""
        v = _plain_voltage(code, y, g, pm)
        if tab is None:
            return v, z
        i = 0
        for law in literal_unroll(_STEPS):
            if code == _STEP_CODES[i]:
                v, z = law(t, y, g, pm, z, tab)
            i += 1
        return v, z
else:
    @njit(**JIT_INLINE_NORC)
    def swing_voltage(code, t, y, g, pm, z, tab):
        """Voltage of the swing-up law with packed ``code``, gains ``g``, model ``pm``, state
        ``z`` and table ``tab`` at time ``t``: ``(volts, new state)``."""
        return _plain_voltage(code, y, g, pm), z


if _OWNERS:
    @njit(**JIT_INLINE_NORC)
    def law_balancing(code, z):
        """Whether the law with packed ``code``, which balances the pendulum itself, is
        balancing it in state ``z`` (False for every other law)."""
        b = False
        i = 0
        for test in literal_unroll(_BALANCING):
            if code == _OWN_CODES[i]:
                b = test(z)
            i += 1
        return b
else:
    @njit(**JIT_INLINE_NORC)
    def law_balancing(code, z):
        """Whether the law with packed ``code`` balances the pendulum itself now (no
        registered law does)."""
        return False
