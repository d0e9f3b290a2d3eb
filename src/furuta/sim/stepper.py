r"""The one-sample stepping API: a closed loop that you call once per sample.

:class:`ClosedLoop` holds a controller (with its model), the sensor chain, the delay line and the
amplifier, and everything they remember between samples (velocity filters, the supervisor's
mode and latched safety stop, the noise generator, queued commands, the run's metrics).  Each
:meth:`ClosedLoop.step` is one call of the compiled per-sample function that the single run and
the batch engine use (:func:`furuta.sim.loop.sample_control`), so a run stepped from Python is
bit-for-bit the run :func:`furuta.simulate` computes (``tests/test_stepper.py``)::

    loop = ClosedLoop(build_controller("tecs+lqr", pm), params=params, sensors=QUBE, rate=500)
    x = x0
    t, x = 0.0, x0
    for k in range(n):
        v = loop.step(t, x)         # what reaches the motor for the next loop.hold seconds
        x = advance(x, v, loop.hold)  # the simulator, or the real QUBE
        t += loop.hold

The real-time loop of the hardware, the Gymnasium environments and the browser lab call it.
``step`` takes the state the sensors read: in simulation the true state (the sensor chain adds
noise, quantization and the velocity filter exactly as :func:`furuta.simulate` does); from
encoders, the measured angles with ``nan`` velocities and a sensor chain that estimates them
(``filter=True``; :meth:`ClosedLoop.step_angles`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.cpython.unsafe.tuple import tuple_setitem

from furuta._inputs import (
    InputError,
    InputTypeError,
    check_instance,
    check_real,
    check_seed,
    check_whole,
)
from furuta._jit import JIT, JIT_INLINE_NORC
from furuta.constants import DEFAULT_RATE
from furuta.control.external import Held, python_law_of
from furuta.control.laws import STEP_CODES
from furuta.control.supervisor import (
    C_MODEL,
    CSTATE0,
    CTRL,
    MODE_NAMES,
    N_CSTATE,
    Supervisor,
    initial_cstate,
    law_decides,
)
from furuta.layout import Layout
from furuta.plant.dynamics import plant_array
from furuta.plant.params import Params
from furuta.sim.loop import sample_act, sample_control
from furuta.sim.metrics import N_MET, metrics_dict, metrics_init
from furuta.sim.result import SimulationError, SimulationTypeError
from furuta.sim.sensors import FILTER0, IDEAL, N_SSTATE, Sensors, make_rng, sense

#: what a stepped loop carries between samples besides the delay ring and the metrics
STEP_STATE = Layout("step-state", [("filter", len(FILTER0)), ("cstate", N_CSTATE), "k", "t",
                                   "v", "h", "mode"])
_F, _CS = STEP_STATE.at.filter, STEP_STATE.at.cstate
_A = STEP_STATE.at
_STOPPED = _CS + 1  # the supervisor's latched stop (CSTATE's second slot)
#: sample count standing for "no planned end" (the final sample of a run holds no interval)
ENDLESS = 2**62


@njit(**JIT_INLINE_NORC)
def _step(t, x0, x1, x2, x3, n, plant, c, tab, s, T, st, rng, ring, met):
    k = int(st[_A.k])
    filt = (st[_F], st[_F + 1], st[_F + 2], st[_F + 3], st[_F + 4])
    cstate = CSTATE0
    for q in range(N_CSTATE):  # element by element: no view of st to count references of
        cstate = tuple_setitem(cstate, q, st[_CS + q])
    filt, cstate, state, v, h, mode = sample_control(
        k, n, t, (x0, x1, x2, x3), filt, cstate, rng[0], plant, c, c[C_MODEL:], tab, s, T,
        ring, met)
    rng[0] = state
    st[_F], st[_F + 1], st[_F + 2], st[_F + 3], st[_F + 4] = filt
    for q in range(N_CSTATE):
        st[_CS + q] = cstate[q]
    st[_A.v], st[_A.h], st[_A.mode] = v, h, mode
    st[_A.t] = t + h
    st[_A.k] = k + 1


@njit(**JIT)
def step_kernel(t, x0, x1, x2, x3, n, plant, c, s, T, st, rng, ring, met):
    """One sample at time ``t`` of a stepped closed loop: :func:`~furuta.sim.loop.sample_control`
    with the carried state in arrays (``st`` laid out as :data:`STEP_STATE`, the generator in
    ``rng[0]``), for a controller whose law keeps no state and reads no table
    (:func:`step_kernel_table` for one that does; an array argument costs the call tens of
    nanoseconds, and this kernel is compiled without the laws with memory).  Writes the applied
    voltage, the hold length and the mode into ``st``, advances its sample counter and sets its
    clock to ``t`` plus the hold."""
    _step(t, x0, x1, x2, x3, n, plant, c, None, s, T, st, rng, ring, met)


@njit(**JIT)
def step_kernel_table(t, x0, x1, x2, x3, n, plant, c, tab, s, T, st, rng, ring, met):
    """:func:`step_kernel` for a controller whose law reads the table ``tab`` (read-only)."""
    _step(t, x0, x1, x2, x3, n, plant, c, tab, s, T, st, rng, ring, met)


@njit(**JIT)
def measure_kernel(x0, x1, x2, x3, s, T, st, rng, y):
    """The first half of a stepped sample of a Python controller: the sensors read the state
    ``(x0, x1, x2, x3)`` (:func:`~furuta.sim.sensors.sense`, the filter carried in ``st``, the
    generator in ``rng[0]``) and the measurement is written into ``y``."""
    filt = (st[_F], st[_F + 1], st[_F + 2], st[_F + 3], st[_F + 4])
    yy, filt, state = sense((x0, x1, x2, x3), s, filt, rng[0], T)
    rng[0] = state
    st[_F], st[_F + 1], st[_F + 2], st[_F + 3], st[_F + 4] = filt
    y[0], y[1], y[2], y[3] = yy


@njit(**JIT)
def act_kernel(t, x0, x1, x2, x3, n, plant, c, tab, s, T, st, rng, ring, met, y):
    """The second half: :func:`~furuta.sim.loop.sample_act` from the measurement ``y``, the
    Python controller's voltage in ``tab[0]``; writes into ``st`` as :func:`step_kernel` does.
    The two halves are :func:`~furuta.sim.loop.sample_control`'s, in its order."""
    k = int(st[_A.k])
    cstate = CSTATE0
    for q in range(N_CSTATE):
        cstate = tuple_setitem(cstate, q, st[_CS + q])
    cstate, state, v, h, mode = sample_act(k, n, t, (x0, x1, x2, x3), (y[0], y[1], y[2], y[3]),
                                           cstate, rng[0], plant, c, c[C_MODEL:], tab, s, T,
                                           ring, met)
    rng[0] = state
    for q in range(N_CSTATE):
        st[_CS + q] = cstate[q]
    st[_A.v], st[_A.h], st[_A.mode] = v, h, mode
    st[_A.t] = t + h
    st[_A.k] = k + 1


def _plain(tab: np.ndarray, c: np.ndarray) -> bool:
    """Whether the packed controller ``c`` with table ``tab`` steps through
    :func:`step_kernel`: no table, and a law without memory (that kernel is compiled without
    them)."""
    return tab.size == 0 and int(c[CTRL.at.swing]) not in STEP_CODES


def step_function(tab: np.ndarray, c: np.ndarray):
    """The kernel that steps the packed controller ``c`` with table ``tab``, and its arguments
    before ``s`` after ``c``: ``(step_kernel, ())`` for a law without memory or table, else
    ``(step_kernel_table, (tab,))``."""
    return (step_kernel, ()) if _plain(tab, c) else (step_kernel_table, (tab,))


def fresh_step_state(c: np.ndarray) -> np.ndarray:
    """The carried state of :func:`step_kernel` before the first sample of the packed
    controller ``c`` (its law's state starts where ``c`` says, :func:`initial_cstate`)."""
    st = STEP_STATE.zeros()
    st[_F:_F + len(FILTER0)] = FILTER0
    st[_CS:_CS + N_CSTATE] = initial_cstate(c)
    return st


class ClosedLoop:
    """A controller, sensors, delay line and amplifier stepped one sample at a time.

    ``controller`` is a :class:`~furuta.control.supervisor.Supervisor` that carries its model
    (``furuta.build_controller`` gives one).  ``params`` (a :class:`~furuta.plant.params.Params`)
    gives the amplifier its ``v_max`` and dead band; ``sensors`` is the chain the controller sees
    through; ``rate`` the sample rate [Hz]; ``seed`` the noise and jitter generator's seed;
    ``n_samples`` the planned number of hold intervals, if any (the sample after the last one
    holds nothing, as in :func:`furuta.simulate`).  A run stepped here is bit for bit the run
    of :func:`furuta.simulate` with the same settings.

    Parameters
    ----------
    controller : Supervisor
        A controller that carries its model.
    params : Params or None, default None
        The amplifier's parameters (default ``Params()``).
    plant : str, default "paper"
        The plant whose parameters ``params`` are.
    sensors : Sensors, default IDEAL
        The sensor chain.
    rate : float, default 1000.0
        Sample rate [Hz].
    seed : int, default 0
        Seed of the noise and jitter.
    n_samples : int or None, default None
        The planned number of hold intervals.
    run_sensors : Sensors or None, default None
        The whole sensor chain of the run, when ``sensors`` is only its host part (on a QUBE:
        the encoders quantize before this loop filters): what a Python controller's
        ``check_run`` is shown (default: ``sensors``).

    Raises
    ------
    SimulationError
        For a controller without a model or settings out of their ranges.

    Examples
    --------
    >>> import furuta
    >>> pm = furuta.controller_model(furuta.plant_array(furuta.Params()))
    >>> loop = furuta.ClosedLoop(furuta.build_controller("tecs+lqr", pm), rate=500)
    >>> v = loop.step(0.0, (0.0, 0.1, 0.0, 0.0))   # volts until the next sample
    >>> loop.k, loop.hold, loop.mode
    (1, 0.002, 'swing')
    """

    def __init__(self, controller: Supervisor, *, params: Params | None = None,
                 plant: str = "paper", sensors: Sensors = IDEAL, rate: float = DEFAULT_RATE,
                 seed: int = 0, n_samples: int | None = None,
                 run_sensors: Sensors | None = None):
        if not isinstance(controller, Supervisor) or controller.model is None:
            raise SimulationError("ClosedLoop needs a Supervisor that carries its model "
                                  "(furuta.build_controller gives one)")
        try:  # the library's argument checks (furuta._inputs), naming the argument
            params = Params() if params is None else check_instance(
                params, Params, "params", "furuta.Params(...) or furuta.get_preset(NAME)")
            check_instance(sensors, Sensors, "sensors", "furuta.Sensors(...), furuta.QUBE or IDEAL")
            rate = check_real(rate, "rate", positive=True)
            seed = check_seed(seed)
            if n_samples is not None:
                n_samples = check_whole(n_samples, "n_samples", 1, ENDLESS)
        except InputTypeError as exc:
            raise SimulationTypeError(str(exc)) from None
        except InputError as exc:
            raise SimulationError(str(exc)) from None
        self.controller = controller
        self.params = params
        self.sensors = sensors
        self.rate = rate
        self.period = 1.0 / self.rate
        self.seed = seed
        self.n_samples = ENDLESS if n_samples is None else n_samples
        self._plant = plant_array(self.params, plant)
        self._c = controller.pack()
        tab = controller.table(self.rate)
        # None: the kernel without a table argument
        self._tab = None if _plain(tab, self._c) else tab
        self._s = sensors.pack()
        law = python_law_of(controller)
        self._held = None
        if law is not None:  # a Python controller: its voltage goes in through the input slot
            try:
                self._held = Held(law.controller, self.rate,
                                  sensors if run_sensors is None else run_sensors)
            except ValueError as exc:
                raise SimulationError(str(exc)) from None
            self._tab = np.zeros(1)
            self._y = np.zeros(4)
        self._calls = True  # False while warming up: the Python controller is not called
        self.reset()

    def reset(self) -> None:
        """Go back to the state before the first sample.

        The same seed; the law's state at its start.
        """
        self._st = fresh_step_state(self._c)
        self._rng = make_rng(self.seed)
        self._ring = np.zeros(N_SSTATE)
        self._met = np.zeros(N_MET)
        metrics_init(self._met, self._c[CTRL.at.catch])
        if self._held is not None:
            self._held.reset()
            self._tab[0] = 0.0

    def step(self, t: float, x) -> float:
        """One sample at time ``t`` [s]: the voltage applied from now until the next sample.

        Parameters
        ----------
        t : float
            The sample's time [s].
        x : sequence of 4 float
            The state as the sensors read it (``[theta, alpha, theta', alpha']``; velocities
            may be ``nan`` when the sensor chain filters the angles).

        Returns
        -------
        float
            The voltage [V], after the delay line and the amplifier.

        Examples
        --------
        >>> import furuta
        >>> pm = furuta.controller_model(furuta.plant_array(furuta.Params()))
        >>> loop = furuta.ClosedLoop(furuta.build_controller("none", pm, voltage=2.0))
        >>> loop.step(0.0, (0.0, 0.0, 0.0, 0.0))
        2.0
        """
        if self._held is not None:
            return self._step_python(float(t), float(x[0]), float(x[1]), float(x[2]),
                                     float(x[3]))
        if self._tab is None:
            step_kernel(float(t), float(x[0]), float(x[1]), float(x[2]), float(x[3]),
                        self.n_samples, self._plant, self._c, self._s, self.period, self._st,
                        self._rng, self._ring, self._met)
        else:
            step_kernel_table(float(t), float(x[0]), float(x[1]), float(x[2]), float(x[3]),
                              self.n_samples, self._plant, self._c, self._tab, self._s,
                              self.period, self._st, self._rng, self._ring, self._met)
        return float(self._st[_A.v])

    def _step_python(self, t: float, x0: float, x1: float, x2: float, x3: float) -> float:
        """A sample of a Python controller: measure, call it where the supervisor uses its
        voltage (:func:`~furuta.control.supervisor.law_decides`), act."""
        st = self._st
        y = self._y
        measure_kernel(x0, x1, x2, x3, self._s, self.period, st, self._rng, y)
        if self._calls and law_decides(self._c, st[_CS], st[_STOPPED], t, y):
            self._tab[0] = self._held(t, y.copy())
        act_kernel(t, x0, x1, x2, x3, self.n_samples, self._plant, self._c, self._tab, self._s,
                   self.period, st, self._rng, self._ring, self._met, self._y)
        return float(st[_A.v])

    def warm_up(self) -> None:
        """Load the compiled per-sample functions now, then :meth:`reset`.

        One sample on a still pendulum (a Python controller is not called), so that the first
        real sample costs what every sample costs: numba loads a cached function on its first
        call, tens of milliseconds.
        """
        self._calls = False
        try:
            self.step(0.0, (0.0, 0.0, math.nan, math.nan) if self.sensors.filter
                      else (0.0, 0.0, 0.0, 0.0))
        finally:
            self._calls = True
        self.reset()

    def step_angles(self, t: float, theta: float, alpha: float) -> float:
        """Take one sample from the measured angles only, like an encoder reading.

        The velocities are unknown (``nan``): the sensor chain's filter estimates them from
        the angles, so the chain must have ``filter=True``.

        Parameters
        ----------
        t : float
            The sample's time [s].
        theta : float
            The measured arm angle [rad].
        alpha : float
            The measured pendulum angle [rad], 0 hanging down.

        Returns
        -------
        float
            The voltage [V] applied from now until the next sample, as :meth:`step` gives it.

        Raises
        ------
        SimulationError
            When the sensor chain does not filter the angles.
        """
        if not self.sensors.filter:
            raise SimulationError("step_angles needs a sensor chain with filter=True "
                                  "(the controller needs velocity estimates)")
        return self.step(t, (theta, alpha, math.nan, math.nan))

    @property
    def t(self) -> float:
        """Time of the next sample [s]: the last sample's time plus its hold."""
        return float(self._st[_A.t])

    @property
    def k(self) -> int:
        """Number of samples taken."""
        return int(self._st[_A.k])

    @property
    def hold(self) -> float:
        """Length of the hold interval that follows the last sample [s] (jittered if the sensor
        chain has jitter; 0 after the final planned sample)."""
        return float(self._st[_A.h])

    @property
    def mode(self) -> str:
        """The supervisor's mode at the last sample: swing, balance, kick or stopped."""
        return MODE_NAMES[int(self._st[_A.mode])]

    @property
    def mode_code(self) -> int:
        """The supervisor's mode at the last sample as an integer: 0 swing, 1 balance, 2 kick,
        3 stopped (the ``mode`` column of a result)."""
        return int(self._st[_A.mode])

    def metrics_array(self) -> np.ndarray:
        """The run's metrics so far as the raw row the engines accumulate.

        The layout :data:`furuta.sim.metrics.MET`, as a row of ``run_batch``: the loop's own
        array, live.

        Returns
        -------
        numpy.ndarray
            The metric row (not a copy: it changes with every step).
        """
        return self._met

    def metrics(self) -> dict:
        """The run's metrics so far.

        Returns
        -------
        dict
            The keys of :data:`furuta.sim.metrics.METRIC_KEYS`, as in ``Result.metrics``.

        Examples
        --------
        >>> import furuta
        >>> pm = furuta.controller_model(furuta.plant_array(furuta.Params()))
        >>> loop = furuta.ClosedLoop(furuta.build_controller("tecs+lqr", pm))
        >>> loop.metrics()["caught_at"] is None
        True
        """
        return metrics_dict(self._met)
