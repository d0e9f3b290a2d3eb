r"""One closed-loop run: :func:`simulate`.

Three engines run the *same* compiled per-sample functions (:mod:`furuta.sim.loop`):

* ``"compiled"`` -- the whole loop in one numba function (:func:`~furuta.sim.loop.run_kernel`);
* ``"python"`` -- a readable Python loop over the same per-sample functions, which also accepts a
  plain Python controller ``f(t, y) -> volts``;
* ``"scipy"`` -- the Python loop with each hold interval integrated by ``solve_ivp``
  (adaptive, ``rtol=atol=1e-11``), to check the fixed-step integrator.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from furuta._compiling import first_call
from furuta._inputs import (
    ENGINE_SAMPLE_COST,
    LIBRARY_LIFT,
    MAX_SUBSTEPS,
    SINGLE_RUN_LIMIT,
    SINGLE_RUN_SPEED,
    InputError,
    InputTypeError,
    check_instance,
    check_real,
    check_seed,
    check_state,
    check_whole,
    check_work,
    run_steps,
    sample_count,
)
from furuta.constants import DEFAULT_RATE
from furuta.control.external import PythonLaw, python_law_of
from furuta.control.feedback_linearization import controller_model
from furuta.control.registry import build_controller
from furuta.control.supervisor import Supervisor
from furuta.plant.dynamics import plant_array
from furuta.plant.linearize import derivative
from furuta.plant.params import Params
from furuta.sim.loop import integrate, run_kernel
from furuta.sim.metrics import (
    N_MET,
    check_divergence,
    check_initial_state,
    metrics_dict,
)
from furuta.sim.result import Result, SimulationError, SimulationTypeError
from furuta.sim.sensors import IDEAL, Sensors, make_rng
from furuta.sim.stepper import ClosedLoop


# ---- the public entry point ---------------------------------------------------------------------
def simulate(
    *,
    params: Params | None = None,
    plant: str = "paper",
    controller: Supervisor | Callable[[float, np.ndarray], float] | None = None,
    controller_params: Params | None = None,
    controller_plant: str = "paper",
    compensate_damping: bool = False,
    x0=(0.0, 0.1, 0.0, 0.0),
    t_final: float = 10.0,
    rate: float = DEFAULT_RATE,
    substeps: int = 1,
    sensors: Sensors = IDEAL,
    seed: int = 0,
    engine: str = "compiled",
    allow_long: bool = False,
) -> Result:
    """Simulate one closed-loop run and return a :class:`Result`.

    ``params``/``plant`` describe the simulated plant; ``controller_params``/``controller_plant``
    the controller's nominal model (default: the same parameters on the eq. (1) model).
    ``controller`` is a :class:`~furuta.control.supervisor.Supervisor` (default: TECS + LQR)
    or a bare Python controller, a callable ``f(t, y) -> volts`` of the measurement or an object
    with ``step(t, y)``, which runs in the swing-up law's place of a supervisor without the
    arm-limit stop (an open-loop input stays one; ``Supervisor(swing=PythonLaw(controller=f),
    balance=None)`` has the stop, and ``build_controller`` gives registered Python controllers
    with it; :mod:`furuta.control.external`).  A controller with Python in it runs in the
    stepped loop (``engine="python"``, the same numbers): ``"compiled"`` hands it there.  A
    supervisor that carries its own model (``build_controller`` gives one) runs
    on that model; ``controller_params``, ``controller_plant`` and ``compensate_damping`` only
    describe it in the settings then.

    Every argument is checked first, naming it (:mod:`furuta._inputs`): a ``params`` that is
    not a :class:`Params` is a :class:`TypeError`, a 2-D ``x0`` or a ``seed`` that is not a
    whole number in ``[0, 2**64 - 1]`` a :class:`SimulationError`.  A run of more than
    :data:`~furuta._inputs.SINGLE_RUN_LIMIT` RK4 steps (samples x substeps, the slower
    engines' cost per sample added) is refused with an estimate of its duration unless
    ``allow_long=True``, the bound that ``furuta simulate`` lifts with ``--yes``.

    Parameters
    ----------
    params : Params or None, default None
        The simulated plant's parameters (default ``Params()``, the QUBE-Servo 2).
    plant : str, default "paper"
        The simulated equations of motion: ``"paper"`` (eq. (1)) or ``"rigid"``.
    controller : Supervisor or callable or None, default None
        The controller (default ``build_controller("tecs+lqr", ...)``, the paper's law), or a
        Python controller ``f(t, y) -> volts``.
    controller_params : Params or None, default None
        The controller's nominal parameters (default: ``params``).
    controller_plant : str, default "paper"
        The controller's nominal equations of motion.
    compensate_damping : bool, default False
        Let the feedback linearization cancel the nominal viscous damping.
    x0 : array_like, default (0.0, 0.1, 0.0, 0.0)
        Initial state ``[theta, alpha, theta_dot, alpha_dot]`` [rad, rad/s].
    t_final : float, default 10.0
        Duration [s].
    rate : float, default 1000.0
        Sample rate of the controller [Hz].
    substeps : int, default 1
        RK4 steps per sample.
    sensors : Sensors, default IDEAL
        The sensor and actuator chain.
    seed : int, default 0
        Seed of the noise and jitter.
    engine : {"compiled", "python", "scipy"}, default "compiled"
        The compiled loop, the readable Python loop (same numbers), or SciPy's ``solve_ivp``
        between samples.
    allow_long : bool, default False
        Run even if the run is longer than the work bound (what ``--yes`` lifts on the
        command line).

    Returns
    -------
    Result
        The trajectory, the metrics (catch time, balance, swings, peak voltage, ...) and the
        settings.

    Raises
    ------
    SimulationError
        For settings that are not acceptable (a :class:`ValueError`).

    Examples
    --------
    >>> import furuta
    >>> r = furuta.simulate(x0=[0, 0.1, 0, 0], t_final=2.0)
    >>> r.x.shape, r.metrics["status"]
    ((2001, 4), 'ok')
    >>> r.metrics["caught_at"] is None     # the paper's law needs about 6 s
    True
    """
    try:
        params = Params() if params is None else check_instance(
            params, Params, "params", "furuta.Params(...) or furuta.get_preset(NAME)")
        if controller_params is not None:
            check_instance(controller_params, Params, "controller_params",
                           "furuta.Params(...) or furuta.get_preset(NAME)")
        check_instance(sensors, Sensors, "sensors", "furuta.Sensors(...), furuta.QUBE or IDEAL")
        rate = check_real(rate, "rate", positive=True)
        t_final = check_real(t_final, "t_final", positive=True)
        substeps = check_whole(substeps, "substeps", 1, MAX_SUBSTEPS)
        seed = check_seed(seed)
        x0 = np.array(check_state(x0), dtype=float)
        if engine not in ENGINE_SAMPLE_COST:
            raise InputError(f"unknown engine {engine!r}; choose from "
                             f"{', '.join(ENGINE_SAMPLE_COST)}")
        n = sample_count(t_final, rate)
        if n < 1:
            raise InputError("t_final is shorter than one sample period")
        if engine == "compiled" and controller is not None and (
                not isinstance(controller, Supervisor) or python_law_of(controller) is not None):
            engine = "python"  # the compiled loop cannot call Python: the stepped one, same numbers
        steps, detail = run_steps(n, substeps, engine)
        check_work(steps, allow_long, limit=SINGLE_RUN_LIMIT, speed=SINGLE_RUN_SPEED,
                   detail=detail, lift=LIBRARY_LIFT)
    except InputTypeError as exc:
        raise SimulationTypeError(str(exc)) from None
    except InputError as exc:
        raise SimulationError(str(exc)) from None
    try:
        check_initial_state(x0)  # the bounds the command line enforces too
    except ValueError as exc:
        raise SimulationError(f"x0: {exc}") from None
    p = plant_array(params, plant)
    own_model = isinstance(controller, Supervisor) and controller.model is not None
    pm = controller.model if own_model else controller_model(
        plant_array(controller_params or params, controller_plant), compensate_damping)
    if controller is None:
        controller = build_controller("tecs+lqr", pm)
    T = 1.0 / rate
    s = sensors.pack()
    rng = make_rng(seed)
    try:
        out_t = np.zeros(n + 1)
        out_x = np.zeros((n + 1, 4))
        out_v = np.zeros(n + 1)
        out_mode = np.zeros(n + 1, dtype=np.int64)
    except MemoryError:
        raise SimulationError(f"{n + 1} samples ({56 * (n + 1) / 2**30:.3g} GiB) do not fit in "
                              "memory: lower the rate or t_final") from None
    met = np.zeros(N_MET)
    if not isinstance(controller, Supervisor):  # a bare Python controller: an open loop
        try:
            controller = Supervisor(swing=PythonLaw(controller=controller), balance=None,
                                    arm_limit=0.0, model=pm)
        except ValueError as exc:
            raise SimulationError(str(exc)) from None
    if engine == "compiled":
        c = controller.pack(pm)
        tab = controller.table(rate)
        with first_call("the closed-loop kernel", kernel=run_kernel):
            m = run_kernel(x0, p, c, tab, s, T, n, int(substeps), rng, True, out_t, out_x,
                           out_v, out_mode, met)
    else:
        loop = ClosedLoop(controller if own_model else controller.with_model(pm),
                          params=params, plant=plant, sensors=sensors, rate=rate, seed=seed,
                          n_samples=n)
        m = _run_python(loop, x0, p, n, int(substeps), (out_t, out_x, out_v, out_mode),
                        engine == "scipy")
        met[:] = loop.metrics_array()
    settings = {
        "plant": plant, "controller_plant": controller_plant, "rate": rate, "t_final": t_final,
        "substeps": int(substeps), "engine": engine, "x0": x0.tolist(), "seed": seed,
        "sensors": sensors.__dict__, "controller": controller.describe(),
        "params": params.as_dict(),
        "controller_params": (controller_params or params).as_dict(),
        "compensate_damping": compensate_damping,
    }
    return Result(t=out_t[:m], x=out_x[:m], voltage=out_v[:m], mode=out_mode[:m],
                  metrics=metrics_dict(met), settings=settings, params=params, plant=p)


def stepped_metrics(controller: Supervisor, *, params: Params, plant: str, x0, t_final: float,
                    rate: float, substeps: int, sensors: Sensors, seed: int) -> np.ndarray:
    """The raw metric row (layout :data:`furuta.sim.metrics.MET`) of one run of ``controller``
    (carrying its model) stepped from Python, without keeping the trajectory: the run that
    ``simulate(engine="python")`` records, for a Python controller the only engine there is.
    The arguments are :func:`simulate`'s, checked by the caller."""
    n = sample_count(t_final, rate)
    loop = ClosedLoop(controller, params=params, plant=plant, sensors=sensors, rate=rate,
                      seed=seed, n_samples=n)
    _run_python(loop, np.asarray(x0, dtype=float), plant_array(params, plant), n,
                int(substeps), None, False)
    return loop.metrics_array().copy()


def _run_python(loop, x0, p, n, substeps, out, use_scipy):
    """The readable loop: :func:`run_kernel` step by step in Python.

    Each sample is one :meth:`ClosedLoop.step <furuta.sim.stepper.ClosedLoop.step>` (the
    compiled :func:`~furuta.sim.loop.sample_control`, or its two halves around a Python
    controller), followed by the hold interval: RK4 (:func:`integrate`, bit-identical to the
    compiled kernel) or ``solve_ivp`` with ``use_scipy``.  ``out`` is ``(t, x, v, mode)``
    arrays to record the run into, or None.  Returns the number of samples; the run's metrics
    are the loop's.
    """
    if use_scipy:
        from scipy.integrate import solve_ivp  # slow to import: the scipy engine only

    def derivative_at(_t, z, v, p):
        return derivative(z, v, p)

    met = loop.metrics_array()
    x = tuple(float(v) for v in x0)
    t = 0.0
    for k in range(n + 1):
        v = loop.step(t, x)
        h = loop.hold
        if out is not None:
            out[0][k], out[1][k], out[2][k], out[3][k] = t, x, v, loop.mode_code
        if k == n:
            return n + 1
        if use_scipy:
            with np.errstate(all="ignore"):
                sol = solve_ivp(derivative_at, (0.0, h), np.array(x), method="DOP853",
                                args=(v, p), rtol=1e-11, atol=1e-11)
            # a failed solve (step size collapsed on a runaway state) stops short of t + h:
            # count it as divergence instead of going on from a stale state
            x = tuple(float(z) for z in sol.y[:, -1]) if sol.success else (np.nan,) * 4
        else:
            x = integrate(x, v, h, substeps, p)
        t += h
        if not check_divergence(x, t, met):
            if out is not None:
                out[0][k + 1], out[1][k + 1] = t, x
                out[2][k + 1], out[3][k + 1] = np.nan, loop.mode_code
            return k + 2
    return n + 1
