r"""The supervisor: a swing-up law, the balance LQR and the switch between them, with the safety
stop and the start-up kick, packed into one flat array for compiled code.

Design
------
Each law is a small compiled function of the *measurement* ``y = [theta, alpha, theta',
alpha']``, of its gains and of the controller's own nominal model ``pm`` (a plant array,
:mod:`furuta.plant.dynamics`).  A controller configuration is packed into one flat float64
array (layout :data:`CTRL`) so that the readable Python loop, the compiled single run, the
parallel batch kernel and the one-sample stepper all execute the very same :func:`supervise`.
The Python classes (:mod:`furuta.control.tecs`, ...) are small, composable descriptions that
validate their gains; the :class:`Supervisor` packs them with its model.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit
from numba.cpython.unsafe.tuple import tuple_setitem
from numba.np.unsafe.ndarray import to_fixed_tuple

from furuta._jit import JIT, JIT_INLINE_NORC
from furuta.constants import ARM_LIMIT, CATCH
from furuta.control.gains import ControllerError, check_gains, gain, gains_of
from furuta.control.law import MAX_GAINS, SwingLaw
from furuta.control.laws import STATE_SLOTS, law_balancing, law_code, swing_voltage
from furuta.control.lqr import LQR, lqr_voltage
from furuta.layout import Layout
from furuta.plant.dynamics import N_PLANT, wrap

# ---- packed controller layout ------------------------------------------------------------------
#: the packed controller: law code, balance mode, supervisor gains, the LQR gain ``K``, the swing
#: law's gains (in its declaration order), the law's state at the start of a run (when a
#: registered law keeps one: :data:`furuta.control.laws.STATE_SLOTS` slots) and the
#: controller's model (a plant array, last: ``c[C_MODEL:]`` is the model)
CTRL = Layout("controller", ["swing", "balance", "catch", "release", "arm_limit",
                             "kick_voltage", "kick_time", ("K", 4), ("gains", MAX_GAINS),
                             *([("state0", STATE_SLOTS)] if STATE_SLOTS else []),
                             ("model", N_PLANT)])
N_CTRL = CTRL.size
_C = CTRL.at
C_MODEL, C_CATCH = _C.model, _C.catch
_G0, _G1 = _C.gains, _C.gains + MAX_GAINS
_K = _C.K
_S0 = CTRL.offsets.get("state0", 0)

BAL_OFF, BAL_LQR, BAL_ALWAYS = 0, 1, 2

# modes recorded per sample
MODE_SWING, MODE_BALANCE, MODE_KICK, MODE_STOPPED = 0, 1, 2, 3
MODE_NAMES = {MODE_SWING: "swing", MODE_BALANCE: "balance", MODE_KICK: "kick",
              MODE_STOPPED: "stopped"}

#: controller state carried from sample to sample: the mode, the latched stop and the swing-up
#: law's own state (a law with memory, :meth:`furuta.control.law.SwingLaw.compiled_with_state`;
#: :data:`furuta.control.laws.STATE_SLOTS` slots, none with the built-in laws)
CSTATE = Layout("controller-state", ["mode", "stopped",
                                     *([("law", STATE_SLOTS)] if STATE_SLOTS else [])])
N_CSTATE = CSTATE.size
_LAW = CSTATE.at.stopped + 1
#: controller state at the start of a run of a law without memory (:func:`initial_cstate`
#: gives the start of any law)
CSTATE0 = (float(MODE_SWING), 0.0) + (0.0,) * STATE_SLOTS
#: the table of a controller whose law reads none (read-only, as every table)
NO_TABLE = np.zeros(0)
NO_TABLE.setflags(write=False)


@njit(**JIT_INLINE_NORC)
def initial_cstate(c):
    """The controller state at the start of a run of the packed controller ``c`` (a tuple or
    an array): swing mode, no stop, the law's state from ``c``'s ``state0`` block."""
    cs = CSTATE0
    for q in range(STATE_SLOTS):
        cs = tuple_setitem(cs, _LAW + q, c[_S0 + q])
    return cs


@njit(**JIT_INLINE_NORC)
def supervise(c, pm, cstate, t, y, tab):
    """Supervisor: one controller evaluation, ``(voltage_command, mode, new_cstate)``.

    ``c`` is the packed configuration, ``pm`` its model part ``c[C_MODEL:]``, ``cstate`` the
    state laid out as :data:`CSTATE` (:func:`initial_cstate` at the start), ``tab`` the law's
    read-only table (:data:`NO_TABLE` for a law without one).  Order of precedence: a latched
    safety stop (``|theta| > arm_limit``: 0 V for the rest of the run); the start-up kick
    (``t < kick_T``); balance (entered when ``|wrap(alpha - pi)| < catch``, left again when it
    exceeds ``release`` if ``release > 0``); otherwise the swing-up law, which alone changes
    the law's state (a law that balances the pendulum itself reports the mode ``balance``
    while it does).
    """
    mode_state, stopped = cstate[0], cstate[1]
    z = cstate[_LAW:]
    if stopped != 0.0:
        return 0.0, MODE_STOPPED, cstate
    if c[_C.arm_limit] > 0.0 and abs(y[0]) > c[_C.arm_limit]:
        return 0.0, MODE_STOPPED, (mode_state, 1.0) + z
    bal = c[_C.balance]
    if bal == BAL_ALWAYS:
        return lqr_voltage(y, c[_K], c[_K + 1], c[_K + 2], c[_K + 3]), MODE_BALANCE, cstate
    if t < c[_C.kick_time]:
        return c[_C.kick_voltage], MODE_KICK, cstate
    if bal == BAL_LQR:
        err = abs(wrap(y[1] - np.pi))
        if mode_state == MODE_BALANCE:
            if c[_C.release] > 0.0 and err > c[_C.release]:
                mode_state = float(MODE_SWING)
        elif err < c[_C.catch]:
            mode_state = float(MODE_BALANCE)
        if mode_state == MODE_BALANCE:
            return (lqr_voltage(y, c[_K], c[_K + 1], c[_K + 2], c[_K + 3]), MODE_BALANCE,
                    (mode_state, stopped) + z)
    v, z = swing_voltage(c[_C.swing], t, y, c[_G0:_G1], pm, z, tab)
    mode = MODE_BALANCE if law_balancing(c[_C.swing], z) else MODE_SWING
    return v, mode, (float(MODE_SWING), stopped) + z


def law_decides(c: np.ndarray, mode_state: float, stopped: float, t: float, y) -> bool:
    """Whether :func:`supervise` will use the swing-up law's voltage at time ``t`` on the
    measurement ``y``, from the controller state ``(mode_state, stopped)`` of the sample
    before, or may hand back to it (``release > 0`` in balance): what a runner of a Python
    controller asks before calling it (:mod:`furuta.control.external`).  The same tests, in
    the same order, as :func:`supervise`."""
    if stopped != 0.0 or (c[_C.arm_limit] > 0.0 and abs(y[0]) > c[_C.arm_limit]):
        return False
    bal = c[_C.balance]
    if bal == BAL_ALWAYS or t < c[_C.kick_time]:
        return False
    if bal == BAL_LQR and c[_C.release] <= 0.0:
        return mode_state != MODE_BALANCE and not abs(wrap(y[1] - np.pi)) < c[_C.catch]
    return True


@njit(**JIT)
def control_step(c, cs, t, y, tab=None):
    """Array form of :func:`supervise`: controller state in ``cs`` (laid out as
    :data:`CSTATE`), the law's table ``tab`` (None: :data:`NO_TABLE`); returns
    ``(voltage_command, mode)``."""
    cstate = to_fixed_tuple(cs, N_CSTATE)
    if tab is None:
        v, mode, cstate = supervise(c, c[C_MODEL:], cstate, t, y, NO_TABLE)
    else:
        v, mode, cstate = supervise(c, c[C_MODEL:], cstate, t, y, tab)
    for q in range(N_CSTATE):
        cs[q] = cstate[q]
    return v, mode


# ---- the Python description ----------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class Supervisor:
    """Hybrid controller: swing-up law, then LQR once ``|wrap(alpha - pi)| < catch``.

    ``release > catch`` re-enables the swing-up when the pendulum falls (0 disables the
    fall-back).  ``arm_limit`` (rad, default 135 deg, the QUBE cable limit; 0 disables) latches
    a 0 V safety stop.  ``kick_voltage`` for ``kick_time`` seconds starts a pendulum at rest.
    ``balance`` is an :class:`~furuta.control.lqr.LQR`, or ``None`` for swing-up only; with
    ``swing=None`` the LQR acts all the time.  ``model`` is the controller's own plant array
    (:func:`furuta.control.feedback_linearization.controller_model`); without one, whoever runs
    the controller supplies it (:func:`furuta.simulate` derives it from its parameters).

    Parameters
    ----------
    swing : SwingLaw or None
        The swing-up law, or None for balance only.
    balance : LQR or None
        The balance controller, or None for swing-up only.
    catch : float, default 0.2
        Hand over to ``balance`` when ``|wrap(alpha - pi)|`` falls below it [rad].
    release : float, default 0.0
        Hand back to ``swing`` when it rises above it [rad]; 0 never hands back.
    arm_limit : float, default 3 pi / 4
        The arm angle [rad] that latches the 0 V stop; 0 disables it.
    kick_voltage : float, default 0.0
        Voltage [V] applied first, for ``kick_time``.
    kick_time : float, default 0.0
        Duration of the kick [s].
    model : numpy.ndarray or None, default None
        The controller's plant array.

    Raises
    ------
    ControllerError
        For settings out of their bounds.

    Examples
    --------
    >>> import furuta
    >>> pm = furuta.controller_model(furuta.plant_array(furuta.Params()))
    >>> sup = furuta.Supervisor(swing=furuta.TECS(), balance=furuta.LQR.design(pm), model=pm)
    >>> sup.catch, sup.arm_limit == 3 * 3.141592653589793 / 4
    (0.2, True)
    """

    swing: SwingLaw | None
    balance: LQR | None
    catch: float = gain(CATCH, unit="rad", lo=0.0, hi=np.pi, lo_open=True, hi_open=True,
                        doc="hand over to the LQR when |alpha - pi| < catch",
                        source="this project (inside the LQR's region of attraction)")
    release: float = gain(0.0, unit="rad", lo=0.0,
                          doc="fall back to the swing-up when |alpha - pi| > release (0 = never)",
                          source="this project")
    arm_limit: float = gain(ARM_LIMIT, unit="rad", lo=0.0, cli=False,
                            doc="latching 0 V safety stop at |theta| > arm_limit (0 = off)",
                            source="the QUBE-Servo's 135 deg cable limit")
    kick_voltage: float = gain(0.0, unit="V", cli=False, doc="start-up kick voltage",
                               source="this project")
    kick_time: float = gain(0.0, unit="s", lo=0.0, cli=False, doc="start-up kick duration",
                            source="this project")
    model: np.ndarray | None = field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        check_gains(self, "supervisor")
        if self.release and self.release <= self.catch:
            raise ControllerError("release threshold must exceed the catch threshold (or be 0)")
        if self.swing is None and self.balance is None:
            raise ControllerError("a supervisor needs a swing-up or a balance controller")
        if self.model is not None:
            m = np.asarray(self.model, dtype=float)
            if m.shape != (N_PLANT,) or not np.all(np.isfinite(m)):
                raise ControllerError(f"the controller's model must be {N_PLANT} finite values")
            object.__setattr__(self, "model", m)

    def with_model(self, model: np.ndarray) -> Supervisor:
        """Return the same controller with ``model`` as its own model.

        Parameters
        ----------
        model : numpy.ndarray
            The controller's plant array (:func:`furuta.controller_model`), SI units.

        Returns
        -------
        Supervisor
            A copy carrying ``model``; every gain, the LQR's ``K`` included, is unchanged (not
            designed again).

        Raises
        ------
        ControllerError
            When ``model`` is not a plant array of finite values.
        """
        return replace(self, model=model)

    def pack(self, model: np.ndarray | None = None) -> np.ndarray:
        """Return the controller as the flat array the compiled code runs.

        Parameters
        ----------
        model : numpy.ndarray or None, default None
            The controller's plant array (:func:`furuta.controller_model`); None uses the
            supervisor's own ``model``.

        Returns
        -------
        numpy.ndarray
            A ``float64`` array in the layout :data:`CTRL`: the swing law's code and gains,
            the LQR's ``K``, the supervisor's settings and the model, as
            :func:`supervise` reads them.

        Raises
        ------
        ControllerError
            When neither ``model`` nor the supervisor gives a model, or the LQR's ``K`` does not
            have 4 finite entries.

        Examples
        --------
        >>> import furuta
        >>> pm = furuta.controller_model(furuta.plant_array(furuta.Params()))
        >>> furuta.Supervisor(swing=furuta.TECS(), balance=None).pack(pm).dtype
        dtype('float64')
        """
        pm = self.model if model is None else np.asarray(model, dtype=float)
        if pm is None:
            raise ControllerError("this controller has no model: give one to pack()")
        c = CTRL.zeros()
        if self.swing is not None:
            c[_C.swing] = law_code(self.swing)
            CTRL.set(c, "gains", self.swing.gain_values())
            if STATE_SLOTS:
                CTRL.set(c, "state0", self.swing.state_values(STATE_SLOTS))
        if self.balance is not None:
            CTRL.set(c, "K", self.balance.gain_vector())
            c[_C.balance] = BAL_LQR if self.swing is not None else BAL_ALWAYS
        for info in gains_of(self):
            c[CTRL.offsets[info.field]] = getattr(self, info.field)
        CTRL.set(c, "model", pm)
        return c

    def table(self, rate: float | None = None) -> np.ndarray:
        """The swing-up law's table, read-only.

        Parameters
        ----------
        rate : float or None, default None
            The sample rate [Hz] of the run it is for: a law planned for one rate
            (:meth:`~furuta.control.law.SwingLaw.check_rate`) refuses another.

        Returns
        -------
        numpy.ndarray
            What every engine hands the compiled law next to :meth:`pack`'s array
            (:data:`NO_TABLE` if the law has none).

        Raises
        ------
        ControllerError
            If the law's table is not finite, or the law was planned for another rate.
        """
        if rate is not None and self.swing is not None:
            self.swing.check_rate(float(rate))
        tab = None if self.swing is None else self.swing.table()
        if tab is None:
            return NO_TABLE
        out = np.array(tab, dtype=np.float64).ravel()
        if not np.all(np.isfinite(out)):
            raise ControllerError(f"the table of {type(self.swing).__name__} is not finite")
        out.setflags(write=False)
        return out

    def describe(self) -> dict:
        """Return the settings of every part as plain JSON data.

        Returns
        -------
        dict
            The supervisor's settings by field name, and under ``"swing"`` and ``"balance"``
            each part's type name and gains (None for a missing part; the LQR without its
            eigenvalues).  This is the ``settings`` a result records.
        """
        d = {info.field: getattr(self, info.field) for info in gains_of(self)}
        for part in ("swing", "balance"):
            obj = getattr(self, part)
            d[part] = None if obj is None else {"type": type(obj).__name__, **{
                k: _plain_value(v) for k, v in obj.__dict__.items()
                if k != "eigenvalues" and not isinstance(v, np.ndarray)}}
        return d


def _plain_value(v):
    """A part's setting as JSON data: tuples as lists, an object (a Python controller) by its
    ``name`` or its type's name."""
    if isinstance(v, tuple):
        return list(v)
    if v is None or isinstance(v, bool | int | float | str | list):
        return v
    return str(getattr(v, "name", "") or getattr(v, "__name__", "") or type(v).__name__)
