r"""Discrete-time closed-loop simulation: sample, compute, hold, integrate.

At each sample ``t_k`` the sensors read the true state (:func:`furuta.sensors.measure`), the
controller computes a voltage (:func:`furuta.controllers.control_step`, or any Python callable
in the readable engine), the command passes the delay line and the amplifier (saturation and
dead band), and the plant is integrated over the hold interval with fixed-step RK4
(``substeps`` steps per sample) or, for reference, with ``scipy.integrate.solve_ivp``.

Three engines run the *same* numba functions:

* ``"compiled"`` -- the whole loop in one numba function (:func:`run_kernel`), also used by the
  batch engine (:mod:`furuta.batch`);
* ``"python"`` -- a readable Python loop over the same per-sample functions, which also accepts a
  plain Python controller ``f(t, y) -> volts``;
* ``"scipy"`` -- the Python loop with each hold interval integrated by ``solve_ivp``
  (adaptive, ``rtol=atol=1e-11``), to check the fixed-step integrator.

Metrics (:data:`METRIC_KEYS`) are accumulated on line, sample by sample, by one function
(:func:`metrics_update`) in every engine, so a batch of a million runs keeps only a few numbers
per run.
"""

from __future__ import annotations

import csv
import io
import json
import math
import numbers
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple

from . import controllers as ctl
from .controllers import N_CTRL
from .model import JIT, JIT_INLINE, N_PLANT, accelerations, amplifier, plant_array, rk4_step, wrap
from .params import Params
from .sensors import (
    FILTER0,
    IDEAL,
    N_SENS,
    N_SSTATE,
    S_DELAY,
    Sensors,
    delay_command,
    make_rng,
    period_next,
    sense,
)

# ---- metrics layout ----------------------------------------------------------------------------
(M_CAUGHT, M_LAST_BAD, M_MAX_TH, M_PEAK_V, M_SUM_V2, M_SWINGS, M_LAST_SIGN, M_STATUS, M_T_END,
 M_STOP_T, M_DIV_T, M_CATCHES, M_FALLS, M_PREV_MODE, M_X0, M_X1, M_X2, M_X3, M_CATCH_THR,
 M_BAL_TOL) = range(20)
N_MET = 20
STATUS_OK, STATUS_DIVERGED, STATUS_ARM_LIMIT = 0, 1, 2
STATUS_NAMES = {STATUS_OK: "ok", STATUS_DIVERGED: "diverged", STATUS_ARM_LIMIT: "arm_limit"}
RUNAWAY_SPEED = 1000.0  # rad/s: far above anything the 10 V motor can reach (about 240 rad/s)
BALANCE_TOL = 0.05  # rad: "balanced" = within this of upright for the whole last second
BALANCE_WINDOW = 1.0  # s

METRIC_KEYS = ("status", "caught_at", "balanced", "max_abs_theta", "peak_abs_voltage",
               "rms_voltage", "energy_v2", "swings", "final_state", "t_end", "arm_limit_at",
               "diverged_at", "catches", "falls")


class SimulationError(ValueError):
    """Settings of a simulation are not acceptable."""


def _is_number(v) -> bool:
    """A real number, numpy scalars included (``bool`` excluded)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)


@njit(**JIT)
def metrics_init(met, catch):
    met[:] = 0.0
    met[M_CAUGHT] = np.nan
    met[M_LAST_BAD] = -np.inf
    met[M_STOP_T] = np.nan
    met[M_DIV_T] = np.nan
    met[M_PREV_MODE] = -1.0
    met[M_CATCH_THR] = catch
    met[M_BAL_TOL] = BALANCE_TOL


@njit(**JIT_INLINE)
def metrics_update(met, t, x, v, mode, h):
    """Accumulate the run's metrics with sample ``(t, x)``, applied voltage ``v`` held for ``h``."""
    err = abs(wrap(x[1] - np.pi))
    if np.isnan(met[M_CAUGHT]):
        if err < met[M_CATCH_THR]:
            met[M_CAUGHT] = t
        else:
            sgn = 1.0 if x[3] > 0.0 else (-1.0 if x[3] < 0.0 else 0.0)
            if sgn != 0.0:
                if met[M_LAST_SIGN] != 0.0 and sgn != met[M_LAST_SIGN]:
                    met[M_SWINGS] += 1.0
                met[M_LAST_SIGN] = sgn
    if err >= met[M_BAL_TOL]:
        met[M_LAST_BAD] = t
    met[M_MAX_TH] = max(met[M_MAX_TH], abs(x[0]))
    met[M_PEAK_V] = max(met[M_PEAK_V], abs(v))
    met[M_SUM_V2] += v * v * h
    if mode == ctl.MODE_BALANCE and met[M_PREV_MODE] != ctl.MODE_BALANCE:
        met[M_CATCHES] += 1.0
    if mode == ctl.MODE_SWING and met[M_PREV_MODE] == ctl.MODE_BALANCE:
        met[M_FALLS] += 1.0
    if mode == ctl.MODE_STOPPED and np.isnan(met[M_STOP_T]):
        met[M_STOP_T] = t
        met[M_STATUS] = STATUS_ARM_LIMIT
    met[M_PREV_MODE] = mode
    met[M_T_END] = t
    for i in range(4):
        met[M_X0 + i] = x[i]


@njit(**JIT_INLINE)
def actuate(v_cmd, k, s, ring, plant):
    """Delay line (only when configured) and amplifier: the voltage applied from sample ``k``."""
    if s[S_DELAY] > 0.0:
        v_cmd = delay_command(v_cmd, s, ring, k)
    return amplifier(v_cmd, plant)


@njit(**JIT_INLINE)
def integrate(x, v, h, substeps, plant):
    """Hold ``v`` for ``h`` seconds: ``substeps`` RK4 steps from the state tuple ``x``."""
    hs = h / substeps
    th, al, thd, ald = x
    for _ in range(substeps):
        th, al, thd, ald = rk4_step(th, al, thd, ald, v, hs, plant)
    return th, al, thd, ald


@njit(**JIT_INLINE)
def check_divergence(x, t, met):
    """Mark the run diverged at ``t`` if the state is non-finite or runs away; ``True`` if fine."""
    if (np.isfinite(x[0]) and np.isfinite(x[1]) and abs(x[2]) < RUNAWAY_SPEED
            and abs(x[3]) < RUNAWAY_SPEED):
        return True
    met[M_STATUS] = STATUS_DIVERGED
    met[M_DIV_T] = t
    met[M_T_END] = t
    return False


@njit(**JIT_INLINE)
def sample_control(k, n, t, x, filt, cstate, state, plant, c, pm, s, T, ring, met):
    """The discrete part of sample ``k`` of ``n`` at time ``t``: measure, control, hold length,
    delay and amplifier, metrics.  Returns ``(filt, cstate, state, v, h, mode)``: the new
    filter, controller and generator states, the applied voltage, the hold length (0 at the
    final sample) and the mode."""
    y, filt, state = sense(x, s, filt, state, T)
    v_cmd, mode, cstate = ctl.supervise(c, pm, cstate, t, y)
    h = 0.0
    if k < n:
        h, state = period_next(T, s, state)
    v = actuate(v_cmd, k, s, ring, plant)
    metrics_update(met, t, x, v, mode, h)
    return filt, cstate, state, v, h, mode


@njit(**JIT_INLINE)
def closed_loop_sample(k, n, t, x, filt, cstate, state, plant, c, pm, s, T, ring, met,
                       substeps):
    """Everything that happens at sample ``k`` of ``n`` of one run, at time ``t``.

    :func:`sample_control` (measure, control, hold length, delay, amplifier, metrics), then --
    except at the final sample ``k == n`` -- integrate the hold interval (:func:`integrate`)
    and check for divergence.  Returns the new ``(t, x, filt, cstate, state)``, the applied
    voltage and mode of this sample, and whether the run goes on.
    """
    filt, cstate, state, v, h, mode = sample_control(k, n, t, x, filt, cstate, state, plant, c,
                                                     pm, s, T, ring, met)
    if k == n:
        return t, x, filt, cstate, state, v, mode, False
    x_new = integrate(x, v, h, substeps, plant)
    t += h
    return t, x_new, filt, cstate, state, v, mode, check_divergence(x_new, t, met)


@njit(**JIT)
def run_kernel(x0, plant_arr, c_arr, s_arr, T, n, substeps, rng, record, out_t, out_x, out_v,
               out_mode, met):
    """The whole closed loop in compiled code: ``n`` hold intervals plus the final sample.

    With ``record`` the trajectory is written to ``out_*`` (length ``n + 1``); otherwise only the
    metrics ``met`` are kept.  Returns the number of recorded samples.

    The state travels as tuples and scalars and the read-only configuration as tuples: values
    in registers, no array reference counting in the hot loop.  The readable loop
    (:func:`_run_python`) runs the same :func:`closed_loop_sample`; the batch kernel
    (:func:`furuta.batch.run_lanes`) its two parts, :func:`sample_control` and the RK4 step.
    """
    plant = to_fixed_tuple(plant_arr, N_PLANT)
    c = to_fixed_tuple(c_arr, N_CTRL)
    s = to_fixed_tuple(s_arr, N_SENS)
    pm = c[ctl.C_MODEL:]
    x = (x0[0], x0[1], x0[2], x0[3])
    filt = FILTER0
    cstate = ctl.CSTATE0
    state = rng[0]
    ring = np.zeros(N_SSTATE)
    metrics_init(met, c[ctl.C_CATCH])
    t = 0.0
    for k in range(n + 1):
        if record:
            out_t[k] = t
            out_x[k, 0], out_x[k, 1], out_x[k, 2], out_x[k, 3] = x
        t, x, filt, cstate, state, v, mode, going = closed_loop_sample(
            k, n, t, x, filt, cstate, state, plant, c, pm, s, T, ring, met, substeps)
        if record:
            out_v[k] = v
            out_mode[k] = mode
        if not going:
            rng[0] = state
            if k == n:
                return n + 1
            if record:  # diverged: keep the offending state
                out_t[k + 1] = t
                out_x[k + 1, 0], out_x[k + 1, 1], out_x[k + 1, 2], out_x[k + 1, 3] = x
                out_v[k + 1] = np.nan
                out_mode[k + 1] = mode
            return k + 2
    return n + 1


# ---- results ----------------------------------------------------------------------------------
def metrics_dict(met: np.ndarray) -> dict:
    """The metrics of one run as plain JSON-serialisable values."""

    def num(v: float):
        return None if not math.isfinite(v) else float(v)

    t_end = float(met[M_T_END])
    status = STATUS_NAMES[int(met[M_STATUS])]
    balanced = bool(status == "ok" and t_end >= BALANCE_WINDOW
                    and met[M_LAST_BAD] <= t_end - BALANCE_WINDOW + 1e-9)
    return {
        "status": status,
        "caught_at": num(met[M_CAUGHT]),
        "balanced": balanced,
        "max_abs_theta": float(met[M_MAX_TH]),
        "peak_abs_voltage": float(met[M_PEAK_V]),
        # None only if V^2 overflowed (|V| > 1e154 on a diverging run): strict JSON has no inf
        "rms_voltage": num(math.sqrt(met[M_SUM_V2] / t_end)) if t_end > 0 else 0.0,
        "energy_v2": num(met[M_SUM_V2]),
        "swings": int(met[M_SWINGS]),
        "final_state": [float(v) for v in met[M_X0:M_X3 + 1]],
        "t_end": t_end,
        "arm_limit_at": num(met[M_STOP_T]),
        "diverged_at": num(met[M_DIV_T]),
        "catches": int(met[M_CATCHES]),
        "falls": int(met[M_FALLS]),
    }


@dataclass(frozen=True)
class Result:
    """One simulated run: the trajectory at the sample instants, the metrics and the settings."""

    t: np.ndarray
    x: np.ndarray  # (n, 4): theta, alpha, theta_dot, alpha_dot
    voltage: np.ndarray  # applied voltage held from t[k] to t[k+1]
    mode: np.ndarray  # controller mode per sample (controllers.MODE_NAMES)
    metrics: dict
    settings: dict = field(default_factory=dict)
    params: Params | None = None
    plant: np.ndarray | None = None

    @property
    def theta(self) -> np.ndarray:
        return self.x[:, 0]

    @property
    def alpha(self) -> np.ndarray:
        return self.x[:, 1]

    def events(self) -> list[dict]:
        """Mode changes, the first catch, a safety stop or divergence, in time order."""
        ev = []
        m = self.mode
        for k in np.flatnonzero(m[1:] != m[:-1]) + 1:
            ev.append({"t": float(self.t[k]), "event": f"mode:{ctl.MODE_NAMES[int(m[k])]}"})
        for key, name in (("caught_at", "caught"), ("arm_limit_at", "arm_limit"),
                          ("diverged_at", "diverged")):
            if self.metrics.get(key) is not None:
                ev.append({"t": self.metrics[key], "event": name})
        return sorted(ev, key=lambda e: e["t"])

    def alpha_ddot(self) -> np.ndarray:
        """True pendulum acceleration at each sample under the applied voltage."""
        p = self.plant
        out = np.empty(len(self.t))
        for k in range(len(self.t)):
            th, al, thd, ald = self.x[k]
            out[k] = accelerations(th, al, thd, ald, self.voltage[k], p)[1]
        return out

    def columns(self) -> dict[str, np.ndarray]:
        return {"t": self.t, "theta": self.x[:, 0], "alpha": self.x[:, 1],
                "theta_dot": self.x[:, 2], "alpha_dot": self.x[:, 3],
                "voltage": self.voltage, "mode": self.mode.astype(int)}

    def to_csv(self, path: str | os.PathLike) -> None:
        """Write ``t, theta, alpha, theta_dot, alpha_dot, voltage, mode`` (atomically)."""
        cols = self.columns()
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(list(cols))
        arr = np.column_stack([cols[k] for k in cols])
        for row in arr:
            w.writerow([repr(float(v)) for v in row[:-1]] + [int(row[-1])])
        atomic_write(path, buf.getvalue().encode())

    def to_npz(self, path: str | os.PathLike) -> None:
        """Write the columns plus ``metrics`` and ``settings`` as JSON strings (atomically)."""
        bio = io.BytesIO()
        np.savez(bio, **self.columns(), metrics=json.dumps(self.metrics),
                 settings=json.dumps(self.settings))
        atomic_write(path, bio.getvalue())

    def save(self, path: str | os.PathLike) -> None:
        p = str(path)
        if p.endswith(".csv"):
            self.to_csv(p)
        elif p.endswith(".npz"):
            self.to_npz(p)
        else:
            raise SimulationError(f"output must end in .csv or .npz: {p}")

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(self.columns())

    def plot(self, fig=None):
        from .plotting import plot_result

        return plot_result(self, fig=fig)


def atomic_write(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, then rename."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        publish(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def publish(tmp: str | os.PathLike, path: str | os.PathLike) -> None:
    """Give a finished temporary file the usual mode (``mkstemp`` makes it 0600) and move it
    to ``path`` in one step, so a reader sees either nothing or the whole file."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, path)


# ---- the public entry point ---------------------------------------------------------------------
def default_controller(name: str, plant: np.ndarray, **gains) -> ctl.Supervisor:
    """Build a named controller (the CLI's ``--controller``) on the nominal ``plant`` model."""
    from .registry import build_controller

    return build_controller(name, plant, **gains)


def simulate(
    *,
    params: Params | None = None,
    plant: str = "paper",
    controller: ctl.Supervisor | Callable[[float, np.ndarray], float] | None = None,
    controller_params: Params | None = None,
    controller_plant: str = "paper",
    compensate_damping: bool = False,
    x0=(0.0, 0.1, 0.0, 0.0),
    t_final: float = 10.0,
    rate: float = 1000.0,
    substeps: int = 1,
    sensors: Sensors = IDEAL,
    seed: int = 0,
    engine: str = "compiled",
) -> Result:
    """Simulate one closed-loop run and return a :class:`Result`.

    ``params``/``plant`` describe the simulated plant; ``controller_params``/``controller_plant``
    the controller's nominal model (default: the same parameters on the eq. (1) model).
    ``controller`` is a :class:`~furuta.controllers.Supervisor` (default: TECS + LQR) or, with
    ``engine="python"`` or ``"scipy"``, any callable ``f(t, y) -> volts`` of the measurement.
    """
    params = params or Params()
    if not (_is_number(rate) and math.isfinite(rate) and rate > 0):
        raise SimulationError(f"rate must be a positive number of Hz, got {rate}")
    if not (_is_number(t_final) and math.isfinite(t_final) and t_final > 0):
        raise SimulationError(f"t_final must be positive, got {t_final}")
    rate, t_final = float(rate), float(t_final)  # numpy scalars too (settings stay JSON-able)
    if int(substeps) != substeps or substeps < 1:
        raise SimulationError(f"substeps must be a positive integer, got {substeps}")
    x0 = np.asarray(x0, dtype=float).reshape(-1)
    if x0.shape != (4,) or not np.all(np.isfinite(x0)):
        raise SimulationError("x0 must be 4 finite numbers: theta alpha theta_dot alpha_dot")
    if engine not in ("compiled", "python", "scipy"):
        raise SimulationError(f"unknown engine {engine!r}")
    p = plant_array(params, plant)
    pm = ctl.controller_model(plant_array(controller_params or params, controller_plant),
                              compensate_damping)
    if controller is None:
        controller = default_controller("tecs+lqr", pm)
    T = 1.0 / rate
    n = int(round(t_final * rate))
    if n < 1:
        raise SimulationError("t_final is shorter than one sample period")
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
    packed = isinstance(controller, ctl.Supervisor)
    if not packed and engine == "compiled":
        raise SimulationError("a Python callable controller needs engine='python' or 'scipy'")
    c = controller.pack(pm) if packed else None
    if engine == "compiled":
        m = run_kernel(x0, p, c, s, T, n, int(substeps), rng, True, out_t, out_x, out_v,
                       out_mode, met)
    else:
        m = _run_python(x0, p, c, controller, s, T, n, int(substeps), rng, out_t, out_x, out_v,
                        out_mode, met, engine == "scipy")
    settings = {
        "plant": plant, "controller_plant": controller_plant, "rate": rate, "t_final": t_final,
        "substeps": int(substeps), "engine": engine, "x0": x0.tolist(), "seed": seed,
        "sensors": sensors.__dict__, "controller": _describe(controller),
        "params": params.as_dict(),
        "controller_params": (controller_params or params).as_dict(),
        "compensate_damping": compensate_damping,
    }
    return Result(t=out_t[:m], x=out_x[:m], voltage=out_v[:m], mode=out_mode[:m],
                  metrics=metrics_dict(met), settings=settings, params=params, plant=p)


def _describe(controller) -> dict:
    if isinstance(controller, ctl.Supervisor):
        d = {k: v for k, v in controller.__dict__.items() if k not in ("swing", "balance")}
        for part in ("swing", "balance"):
            obj = getattr(controller, part)
            d[part] = None if obj is None else {"type": type(obj).__name__, **{
                k: (list(v) if isinstance(v, tuple) else v) for k, v in obj.__dict__.items()
                if k != "eigenvalues"}}
        return d
    return {"type": "python-callable", "name": getattr(controller, "__name__", "?")}


def _run_python(x0, p, c, controller, s, T, n, substeps, rng, out_t, out_x, out_v, out_mode,
                met, use_scipy):
    """The readable loop: :func:`run_kernel` step by step in Python.

    With a packed controller and RK4 it calls :func:`closed_loop_sample` like the compiled
    kernel (bit-identical results); with a Python callable ``controller(t, y) -> volts`` or
    ``use_scipy`` it spells the sample out with the same compiled pieces, integrating each hold
    interval with ``solve_ivp`` in the latter case.
    """
    from scipy.integrate import solve_ivp

    from .model import derivative

    def derivative_at(_t, z, v, p):
        return derivative(z, v, p)

    pm = c[ctl.C_MODEL:] if c is not None else None
    x = tuple(float(v) for v in x0)
    filt = FILTER0
    cstate = ctl.CSTATE0
    state = np.uint64(rng[0])
    ring = np.zeros(N_SSTATE)
    metrics_init(met, c[ctl.C_CATCH] if c is not None else 0.2)
    t = 0.0
    for k in range(n + 1):
        out_t[k], out_x[k] = t, x
        if c is not None and not use_scipy:
            t, x, filt, cstate, state, v, mode, going = closed_loop_sample(
                k, n, t, x, filt, cstate, np.uint64(state), p, c, pm, s, T, ring, met,
                substeps)
        else:
            y, filt, state = sense(x, s, filt, np.uint64(state), T)
            if c is not None:
                v_cmd, mode, cstate = ctl.supervise(c, pm, cstate, t, y)
            else:
                v_cmd, mode = float(controller(t, np.array(y))), ctl.MODE_SWING
            h = 0.0
            if k < n:
                h, state = period_next(T, s, np.uint64(state))
            v = actuate(v_cmd, k, s, ring, p)
            metrics_update(met, t, x, v, mode, h)
            going = k < n
            if going:
                if use_scipy:
                    with np.errstate(all="ignore"):
                        sol = solve_ivp(derivative_at, (0.0, h), np.array(x), method="DOP853",
                                        args=(v, p), rtol=1e-11, atol=1e-11)
                    # a failed solve (step size collapsed on a runaway state) stops short of
                    # t + h: count it as divergence instead of going on from a stale state
                    x = tuple(float(z) for z in sol.y[:, -1]) if sol.success else (np.nan,) * 4
                else:
                    x = integrate(x, v, h, substeps, p)
                t += h
                going = check_divergence(x, t, met)
        out_v[k], out_mode[k] = v, mode
        if not going:
            rng[0] = state
            if k == n:
                return n + 1
            out_t[k + 1], out_x[k + 1], out_v[k + 1], out_mode[k + 1] = t, x, np.nan, mode
            return k + 2
    return n + 1
