"""``furuta bench``: measured speed of the simulator and the controllers (never a timed test)."""

from __future__ import annotations

import os
import platform
import time

import numba
import numpy as np
from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple
from scipy.integrate import solve_ivp

import furuta.plant.dynamics as dynamics
from furuta.control.feedback_linearization import controller_model
from furuta.control.registry import CONTROLLERS, build_controller, is_python, planned
from furuta.control.supervisor import N_CSTATE, NO_TABLE, control_step
from furuta.plant.dynamics import N_PLANT, plant_array, rk4_step
from furuta.plant.linearize import derivative
from furuta.plant.params import Params
from furuta.sim.batch import LANES, metrics_table, run_batch
from furuta.sim.loop import integrate, run_kernel
from furuta.sim.metrics import N_MET
from furuta.sim.sensors import IDEAL, QUBE, make_rng
from furuta.sim.stepper import ClosedLoop
from furuta.sim.threads import limit_threads, num_threads


def machine() -> dict:
    """The CPU, its cores and the Python and NumPy versions, for every printed figure."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__}


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, for figures taken on a shared machine."""
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "?"


def machine_line(**extra: str) -> str:
    """:func:`machine` (and ``extra`` versions) in one line, for the benchmark scripts."""
    m = machine()
    more = "".join(f", {k} {v}" for k, v in extra.items())
    return f"{m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}{more}"


def _best(fn, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def run_bench(*, quick: bool = False, batch: bool = True, progress: bool = True) -> dict:
    """Measure and return the figures (and print them unless ``progress`` is False)."""
    say = print if progress else (lambda *a, **k: None)
    rep = 3 if quick else 10
    p = plant_array(Params())
    pm = controller_model(p)
    out: dict = {"machine": machine(), "numba": numba.__version__}

    # first call (compile or load from cache) of the closed loop
    c = build_controller("tecs+lqr", pm).pack(pm)
    s = IDEAL.pack()
    x0 = np.array([0.0, 0.1, 0.0, 0.0])
    n = 15000
    T = 1e-3
    bufs = (np.zeros(n + 1), np.zeros((n + 1, 4)), np.zeros(n + 1),
            np.zeros(n + 1, dtype=np.int64))
    met = np.zeros(N_MET)

    def single(record=True):
        run_kernel(x0, p, c, NO_TABLE, s, T, n, 1, make_rng(0), record, *bufs, met)

    t0 = time.perf_counter()
    single()
    out["first_call_s"] = time.perf_counter() - t0
    t_single = _best(single, rep)
    out["single_run_ms"] = t_single * 1e3
    out["closed_loop_steps_per_s"] = n / t_single
    say(f"machine: {out['machine']['cpu']} ({out['machine']['cores']} cores)")
    say(f"first call (compile or cache load): {out['first_call_s']:.2f} s")
    say(f"single 15 s TECS+LQR run at 1 kHz, compiled, recorded: {out['single_run_ms']:.2f} ms "
        f"({out['closed_loop_steps_per_s']:.3g} closed-loop steps/s)")

    # open-loop plant steps (RK4) for one trajectory
    @njit(cache=False, error_model="numpy")
    def plant_loop(m, p_arr):
        p = to_fixed_tuple(p_arr, N_PLANT)  # as in the simulation kernel
        th, al, thd, ald = 0.0, 1.0, 0.0, 0.0
        for _ in range(m):
            th, al, thd, ald = rk4_step(th, al, thd, ald, 0.0, 1e-3, p)
        return al

    plant_loop(10, p)
    m = 1_000_000
    t_plant = _best(lambda: plant_loop(m, p), max(2, rep // 3))
    out["plant_steps_per_s"] = m / t_plant
    say(f"plant RK4 steps per second (one trajectory): {out['plant_steps_per_s']:.3g}")

    # controller calls from plain Python (what a 1 kHz hardware loop pays per sample)
    y = np.array([0.1, 0.3, 0.2, -0.5])
    calls = {}
    for name in CONTROLLERS:
        if planned(name) or is_python(name):  # timed with its plan (docs/tracking.md); a
            continue                           # Python controller is not a compiled call
        cc = build_controller(name, pm).pack(pm)
        cs = np.zeros(N_CSTATE)
        control_step(cc, cs, 1.0, y)
        k = 20000

        def loop(cc=cc, cs=cs, k=k):
            f = control_step
            for _ in range(k):
                f(cc, cs, 1.0, y)

        calls[name] = _best(loop, max(2, rep // 3)) / k * 1e6
    out["controller_call_us"] = calls
    say("controller call from Python [us]: " + ", ".join(f"{k} {v:.2f}" for k, v in calls.items()))

    out.update(bench_step(pm, quick=quick, say=say))
    if batch:
        out.update(bench_batch(quick=quick, say=say))
    return out


def bench_step(pm, *, quick: bool = False, say=print) -> dict:
    """Cost of one :meth:`furuta.sim.stepper.ClosedLoop.step` from Python (the real-time loop,
    the Gymnasium environments and the lab pay it once per sample), with the QUBE's sensors, and
    of a sample plus one RK4 hold interval (a Python-driven simulation)."""
    params = Params()
    p = plant_array(params)
    loop = ClosedLoop(build_controller("tecs+lqr", pm), params=params, sensors=QUBE)
    x = (0.0, 0.1, 0.0, 0.0)
    loop.step(0.0, x)  # compile or load outside the timing
    k = 5000 if quick else 50000

    def steps():
        step = loop.step
        for i in range(k):
            step(i * 1e-3, x)

    per_step = _best(steps, 3) / k
    loop.reset()

    def steps_and_plant():
        xx = x
        step = loop.step
        for i in range(k):
            v = step(i * 1e-3, xx)
            xx = integrate(xx, v, 1e-3, 1, p)

    integrate(x, 0.0, 1e-3, 1, p)
    per_sim = _best(steps_and_plant, 3) / k
    say(f"one ClosedLoop.step from Python (TECS+LQR, QUBE sensors): {per_step * 1e6:.2f} us; "
        f"with an RK4 hold interval: {per_sim * 1e6:.2f} us per sample")
    return {"step_us": per_step * 1e6, "step_and_integrate_us": per_sim * 1e6}


def bench_batch(*, quick: bool = False, say=print) -> dict:
    """Closed-loop steps per second of the batch kernel (TECS + LQR, 1 kHz, 1 RK4 step/sample),
    and the speed-ups over a plain NumPy loop and over ``solve_ivp`` on one trajectory."""
    p = plant_array(Params())
    pm = controller_model(p)
    c = build_controller("tecs+lqr", pm).pack()
    s = IDEAL.pack()
    n_runs = 256 if quick else 2048
    t_final = 10.0
    rng = np.random.default_rng(0)
    x0 = np.zeros((n_runs, 4))
    x0[:, 1] = rng.uniform(-0.3, 0.3, n_runs)
    t0 = time.perf_counter()
    run_batch(x0[:2], p, c, s, t_final=0.01)
    compile_s = time.perf_counter() - t0
    best = float("inf")
    for _ in range(2 if quick else 3):
        t0 = time.perf_counter()
        run_batch(x0, p, c, s, t_final=t_final)
        best = min(best, time.perf_counter() - t0)
    steps = n_runs * t_final * 1000
    sps = steps / best
    threads = num_threads()
    say(f"batch: {n_runs} runs x {t_final:g} s at 1 kHz in {best:.2f} s = {sps:.3g} closed-loop "
        f"RK4 steps/s on {threads} threads (first call {compile_s:.2f} s); {N_MET * 8} bytes of "
        "metrics per run")
    with limit_threads(1):
        t0 = time.perf_counter()
        run_batch(x0[: n_runs // 4], p, c, s, t_final=t_final)
        one = steps / 4 / (time.perf_counter() - t0)
    say(f"batch on one thread: {one:.3g} steps/s ({LANES} runs per SIMD group); "
        f"{threads} threads are {sps / one:.2f}x faster")
    acc = _step_accuracy(x0[:256], p, c, s, t_final)
    say(f"one RK4 step per sample vs 8: catch times differ by at most {acc['max_dcatch_s']:.3g} s"
        f" over {acc['runs']} runs, balanced verdicts agree in {acc['same_verdict']:.1%}, "
        f"max|theta| differs by at most {acc['max_dtheta_rad']:.2g} rad")
    numpy_sps = _numpy_loop_rate(p, c)
    scipy_sps = _scipy_rate(p, c)
    say(f"plain NumPy loop: {numpy_sps:.3g} steps/s (batch is {sps / numpy_sps:.0f}x faster); "
        f"solve_ivp per sample: {scipy_sps:.3g} steps/s ({sps / scipy_sps:.0f}x)")
    return {"batch_steps_per_s": sps, "batch_runs": n_runs, "batch_first_call_s": compile_s,
            "batch_threads": threads, "batch_steps_per_s_one_thread": one,
            "batch_bytes_per_run": N_MET * 8, "numpy_steps_per_s": numpy_sps,
            "scipy_steps_per_s": scipy_sps, "speedup_vs_numpy": sps / numpy_sps,
            "speedup_vs_scipy": sps / scipy_sps}


def _step_accuracy(x0, p, c, s, t_final) -> dict:
    """How much the metrics move when each 1 ms sample takes 8 RK4 steps instead of 1."""
    m1 = run_batch(x0, p, c, s, t_final=t_final, substeps=1)
    m8 = run_batch(x0, p, c, s, t_final=t_final, substeps=8)
    a, b = metrics_table(m1), metrics_table(m8)
    dcatch = [abs(u["caught_at"] - v["caught_at"]) for u, v in zip(a, b, strict=True)
              if u["caught_at"] is not None and v["caught_at"] is not None]
    return {"runs": len(a),
            "max_dcatch_s": max(dcatch) if dcatch else 0.0,
            "same_verdict": float(np.mean([u["balanced"] == v["balanced"]
                                           for u, v in zip(a, b, strict=True)])),
            "max_dtheta_rad": float(max(abs(u["max_abs_theta"] - v["max_abs_theta"])
                                        for u, v in zip(a, b, strict=True)))}


def _numpy_loop_rate(p, c, n: int = 2000) -> float:
    """A plain NumPy/Python closed loop (no numba), same equations via ``.py_func``."""
    # Call the pure-Python originals of the compiled functions: the same source, interpreted.
    mdl = dynamics
    step = rk4_step.py_func
    saved = {}
    for name in ("accelerations", "mass_matrix_sc", "bias_forces_sc", "potential_forces_sc",
                 "friction_forces", "motor_torque"):
        saved[name] = getattr(mdl, name)
        setattr(mdl, name, saved[name].py_func)
    try:
        x = np.array([0.0, 0.1, 0.0, 0.0])
        cs = np.zeros(N_CSTATE)
        control_step(c, cs, 0.0, x)  # compile or load outside the timing
        t0 = time.perf_counter()
        for k in range(n):
            v, _ = control_step(c, cs, k * 1e-3, x)
            x = np.array(step(x[0], x[1], x[2], x[3], min(max(v, -10.0), 10.0), 1e-3, p))
        return n / (time.perf_counter() - t0)
    finally:
        for name, f in saved.items():
            setattr(mdl, name, f)


def _scipy_rate(p, c, n: int = 300) -> float:
    x = np.array([0.0, 0.1, 0.0, 0.0])
    cs = np.zeros(N_CSTATE)
    control_step(c, cs, 0.0, x)
    derivative(x, 0.0, p)
    t0 = time.perf_counter()
    for k in range(n):
        v, _ = control_step(c, cs, k * 1e-3, x)
        v = min(max(v, -10.0), 10.0)
        x = solve_ivp(lambda _t, z, v=v: derivative(z, v, p), (0, 1e-3), x, rtol=1e-9,
                      atol=1e-9).y[:, -1]
    return n / (time.perf_counter() - t0)
