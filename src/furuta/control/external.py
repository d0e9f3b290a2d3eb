r"""A controller written in Python, run inside the supervisor: :class:`PythonLaw`.

Any Python controller -- a function ``f(t, y) -> volts``, or an object with ``step(t, y) ->
volts`` and optionally ``reset()``, ``rate`` and ``check_run(rate, sensors)`` -- takes the
swing-up law's place in a :class:`~furuta.control.supervisor.Supervisor`.  The supervisor
around it is the compiled one of every other controller: the latched 0 V stop at the arm limit,
the start-up kick, the hand-over to the balance LQR (``NAME+lqr``), the modes and the run's
metrics, in every engine that steps a loop from Python (``furuta.simulate`` with
``engine="python"`` or ``"scipy"``, :class:`furuta.ClosedLoop`, the real-time loop, the lab,
the robustness study's rows of Python controllers).

How it runs: the compiled law of :class:`PythonLaw` reads its voltage from a one-slot input
(its "table"); at each sample the runner measures (:func:`furuta.sim.sensors.sense`), calls the
Python controller on that measurement (:class:`Held`) when the supervisor will use its voltage
(:func:`furuta.control.supervisor.law_decides`), writes the voltage into the input, and lets
the supervisor finish the sample (:func:`furuta.sim.loop.sample_act`): the two halves of the
per-sample function every compiled engine runs.  The compiled batch engine cannot call Python
and refuses such a controller.  An exception inside the controller, or a voltage that is not
finite, is a :class:`~furuta.control.gains.ControllerError` naming the controller and the
sample time: on hardware the run ends in the one safe stop with the stop reason ``error``.

Rates: a controller with a ``rate`` attribute [Hz] is called at that rate inside a faster loop
(the loop's rate must be a whole multiple of it): at its first call and every
``loop_rate / rate``-th sample after it, its voltage held in between; without one it is called
at every sample.  It is not called where the supervisor does not use its voltage: during the
start-up kick, in balance (unless ``release`` can hand back to it), at the sample that latches
the safety stop and after it.  A controller that keeps a state should have ``reset()``: every
run (every sample of a robustness row) calls it first.

The registry (:func:`python_controllers`) names the package's own Python controllers and those
of other packages, added through the same plugin route as compiled laws
(``FURUTA_CONTROLLER_PLUGINS`` or the entry-point group ``furuta.controllers``): a plugin that
is not a compiled law but a class or function with a ``name`` attribute and a ``step``
method (or a call) is a Python controller.  Each gives ``NAME`` and ``NAME+lqr``.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numba import njit

from furuta._jit import JIT_INLINE_NORC, controller_plugins
from furuta.control.gains import ControllerError
from furuta.control.law import SwingLaw

#: the learned policy's controller name: ``--policy FILE`` chooses its file (``policy`` and
#: ``policy+lqr``; :mod:`furuta.control.policy`)
POLICY = "policy"

#: the package's own Python controllers: name -> ``module:attribute`` (imported when built)
BUILTIN: dict[str, str] = {POLICY: "furuta.control.policy:PolicyController"}


def shipped_policy(lqr: bool):
    """The path of the shipped policy file of ``policy+lqr`` (``lqr``) or ``policy``."""
    from furuta.control import policy  # numpy only, but its file is needed only here

    return policy.SHIPPED_LQR if lqr else policy.SHIPPED


def is_python_controller(obj) -> bool:
    """Whether ``obj`` can run as a Python controller: it has a ``step(t, y)`` method, or is
    itself a callable ``f(t, y)`` (a function, or a class whose instances step)."""
    return callable(getattr(obj, "step", None)) or callable(obj)


@dataclass(frozen=True, kw_only=True)
class PythonLaw(SwingLaw):
    """A Python controller in the swing-up law's place (module docstring).

    Parameters
    ----------
    controller : callable or object
        ``f(t, y) -> volts``, or an object with ``step(t, y) -> volts`` (and optionally
        ``reset()``, ``rate`` [Hz] and ``check_run(rate, sensors) -> str | None``); ``y`` is the
        measurement ``[theta, alpha, theta', alpha']`` (alpha = 0 hanging, pi upright).

    Raises
    ------
    ControllerError
        When ``controller`` can be neither stepped nor called.

    Examples
    --------
    >>> import furuta
    >>> pm = furuta.controller_model(furuta.plant_array(furuta.Params()))
    >>> law = furuta.PythonLaw(controller=lambda t, y: -2.0 * y[0])
    >>> sup = furuta.Supervisor(swing=law, balance=None, model=pm)
    >>> loop = furuta.ClosedLoop(sup, rate=500)
    >>> loop.step(0.0, (0.5, 0.1, 0.0, 0.0))
    -1.0
    """

    title: ClassVar[str] = "a controller written in Python"
    #: not a name of the command line: Python controllers are named by :func:`python_controllers`
    external: ClassVar[bool] = True

    controller: object = field(default=None, repr=False)  # compared by identity

    def check(self) -> None:
        """Refuse a controller that can be neither stepped nor called (a ControllerError)."""
        if self.controller is None or not is_python_controller(self.controller):
            raise ControllerError(f"a Python controller must be a callable f(t, y) -> volts or "
                                  f"have a step(t, y) method, got {self.controller!r}")

    @property
    def label(self) -> str:
        """The controller's name (its ``name`` attribute, else its type's or function's)."""
        c = self.controller
        return str(getattr(c, "name", "") or getattr(c, "__name__", "") or type(c).__name__)

    def table(self) -> np.ndarray:
        """The law's one-slot input, 0 V (a runner writes into a copy of its own).

        Returns
        -------
        numpy.ndarray
            One zero: the voltage slot that the compiled law reads.
        """
        return np.zeros(1)


@PythonLaw.compiled_with_state
@njit(**JIT_INLINE_NORC)
def python_voltage(t, y, g, pm, z, tab):
    """The voltage the runner wrote into the input slot before this sample (0 V for an engine
    that gives no input: the compiled loops, which refuse or hand over such a controller)."""
    return (tab[0] if tab.shape[0] > 0 else 0.0), z


def hold_samples(loop_rate: float, control_rate: float | None) -> int:
    """Loop samples per call of a controller at ``control_rate`` [Hz] (None: every sample):
    ``loop_rate / control_rate``, which must be a whole number.

    Raises
    ------
    ControllerError
        When the ratio is not whole, or a rate is not a positive number.
    """
    if not (isinstance(loop_rate, int | float | np.floating) and loop_rate > 0
            and math.isfinite(loop_rate)):
        raise ControllerError(f"loop rate must be a positive number of Hz, got {loop_rate!r}")
    if control_rate is None:
        return 1
    if not (isinstance(control_rate, int | float | np.floating) and 0 < control_rate
            and math.isfinite(control_rate)):
        raise ControllerError(f"control rate must be a positive number of Hz, got "
                              f"{control_rate!r}")
    ratio = loop_rate / control_rate
    every = round(ratio)
    if every < 1 or abs(ratio - every) > 1e-9 * ratio:
        raise ControllerError(f"the controller runs at {control_rate:g} Hz, which does not divide "
                              f"the loop rate {loop_rate:g} Hz into whole samples: run the loop "
                              f"at a whole multiple of {control_rate:g} Hz")
    return int(every)


class Held:
    """A Python controller as a runner calls it: at its own rate inside the loop's, its voltage
    held in between and checked finite.

    Parameters
    ----------
    controller : callable or object
        The Python controller (:class:`PythonLaw`).
    loop_rate : float
        The loop's sample rate [Hz].
    sensors : furuta.Sensors or None, default None
        The run's sensor chain, handed to the controller's ``check_run``.

    Raises
    ------
    ControllerError
        When the controller refuses the run (its ``check_run`` names why) or its rate does
        not divide the loop's.
    """

    def __init__(self, controller, loop_rate: float, sensors=None):
        check = getattr(controller, "check_run", None)
        if callable(check):
            problem = check(float(loop_rate), sensors)
            if problem:
                raise ControllerError(str(problem))
        self.every = hold_samples(float(loop_rate), getattr(controller, "rate", None))
        step = getattr(controller, "step", None)
        self._step = step if callable(step) else controller
        self._reset = getattr(controller, "reset", None)
        self.name = str(getattr(controller, "name", "") or getattr(controller, "__name__", "")
                        or type(controller).__name__)
        self.k = 0
        self.v = 0.0

    def reset(self) -> None:
        """Before a run: the controller's own ``reset()``, if it has one, and the hold."""
        if callable(self._reset):
            self._reset()
        self.k = 0
        self.v = 0.0

    def __call__(self, t: float, y: np.ndarray) -> float:
        """The voltage [V] the controller asks for at sample time ``t`` from measurement ``y``."""
        if self.k % self.every == 0:
            try:
                v = float(self._step(t, y))
            except Exception as exc:  # the runner stops on it: one line naming what failed
                raise ControllerError(f"the Python controller {self.name} failed at t = "
                                      f"{t:.4f} s: {type(exc).__name__}: {exc}") from exc
            if not math.isfinite(v):
                raise ControllerError(f"the Python controller {self.name} returned {v} V at "
                                      f"t = {t:.4f} s")
            self.v = v
        self.k += 1
        return self.v


def python_law_of(controller) -> PythonLaw | None:
    """The :class:`PythonLaw` a supervisor runs (its ``swing``), or None."""
    swing = getattr(controller, "swing", None)
    return swing if isinstance(swing, PythonLaw) else None


def _registry() -> dict[str, object]:
    out: dict[str, object] = dict(BUILTIN)
    for obj in controller_plugins(python=True):
        name = str(obj.name)
        if name in out or "+" in name or not name.strip():
            raise ImportError(f"furuta: the Python controller plugin {obj!r} is named {name!r}, "
                              "which is taken or not a name (no '+'): give it a name of its own")
        out[name] = obj
    return out


def python_controllers() -> tuple[str, ...]:
    """The names of the registered Python controllers (the package's and the plugins')."""
    return tuple(_registered())


def make_python_controller(name: str, options: dict | None = None):
    """A new instance of the registered Python controller ``name`` (a class is called with
    ``options``; a function is the controller itself and takes none).

    Raises
    ------
    ControllerError
        For an unknown name, or options the controller does not take.
    """
    registry = _registered()
    if name not in registry:
        raise ControllerError(f"unknown Python controller {name!r}; choose from "
                              f"{', '.join(registry)}")
    obj = registry[name]
    if isinstance(obj, str):
        mod, _, attr = obj.partition(":")
        obj = getattr(importlib.import_module(mod), attr)  # the package's own, by name
    options = dict(options or {})
    if isinstance(obj, type):
        try:
            return obj(**options)
        except TypeError as exc:
            raise ControllerError(f"{name}: {exc}") from None
    if options:
        raise ControllerError(f"{name} takes no options, got {', '.join(sorted(options))}")
    return obj


_REGISTRY: dict[str, object] = {}


def _registered() -> dict[str, object]:
    if not _REGISTRY:
        _REGISTRY.update(_registry())
    return _REGISTRY
