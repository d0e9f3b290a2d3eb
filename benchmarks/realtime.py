"""Benchmark (not a test) of the real-time loop: a virtual run on the wall clock.

    python benchmarks/realtime.py                 # 60 s at 500 Hz, then 60 s at 1 kHz
    python benchmarks/realtime.py --seconds 10 --rates 1000 --spin 2e-4
    python benchmarks/realtime.py --controller traj+lqr --rates 500 --seconds 30 --rt-priority 50

Each run is ``furuta run --hardware virtual`` (by default tecs+lqr with the start kick; the
realistic QUBE-Servo 2, hanging at rest) through the same Session, policy and virtual QUBE as the
command.  ``--controller`` names another one (repeat it to compare controllers in one run);
``traj+lqr`` is planned for each rate before its loop starts, as ``furuta run`` plans it (on the
preset, for the realistic sensor chain, at its default margin; a plan solve of seconds the first
time, then cached).
It prints, per rate: the late samples (a sample is late when its voltage went out more than half
a period after it was due; target <= 0.1 %), the 99th percentile and the largest lateness, the
99th percentile and the largest compute time per sample (read returned -> voltage written;
target p99 <= 0.2 ms), and the CPU used (process time over wall time: the spin-wait of the clock
is most of it), with the machine and its load average before and after.
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import furuta
from furuta import ClosedLoop, build_controller, controller_model, plant_array
from furuta.constants import TRACKING_MARGIN
from furuta.hardware import ControllerPolicy, Limits, Session, VirtualQube, WallClock
from furuta.hardware.loop import START_KICK
from furuta.hardware.virtual import host_sensors
from furuta.sim.fidelity import apply_fidelity
from furuta.studies.bench import load_average, machine_line


def machine() -> str:
    return machine_line(kernel=f"{platform.system()} {platform.release()}",
                        furuta=furuta.__version__)


def load() -> str:
    return load_average()


def controller(name: str, rate: float, sensors):
    """The controller of ``furuta run --hardware virtual --controller NAME`` at ``rate``: the
    start kick for a swing-up law, ``traj+lqr`` planned (as ``furuta.cli.tracking``)."""
    if name == "traj+lqr":
        from furuta.studies.optimal.tracking import traj_lqr_controller  # CasADi: only here

        return traj_lqr_controller(furuta.Params(), rate=rate, sensors=sensors,
                                   margin=TRACKING_MARGIN)
    pm = controller_model(plant_array(furuta.Params()))
    kick = {} if name in ("lqr", "none") else {"kick_voltage": START_KICK[0],
                                                 "kick_time": START_KICK[1]}
    return build_controller(name, pm, **kick)


def one_run(rate: float, seconds: float, spin: float, priority: int = 0, ctrl=None) -> dict:
    params, sensors = apply_fidelity(furuta.Params(), "realistic")
    ctrl = controller("tecs+lqr", rate, sensors) if ctrl is None else ctrl
    n = int(round(seconds * rate))
    cl = ClosedLoop(ctrl, params=params, sensors=host_sensors(sensors), rate=rate, n_samples=n)
    q = VirtualQube(params, sensors=sensors, clock=WallClock(spin=spin))
    policy = ControllerPolicy(cl)
    w0 = time.perf_counter()
    with Session(q, rate, limits=Limits(v_max=params.v_max), priority=priority) as s:
        s.start()
        log = s.run(policy, n)
    wall = time.perf_counter() - w0
    t = log.timing()
    late = log.cols["late"]
    return {"rate": rate, "samples": log.samples, "stop": log.stop_reason,
            "late": t["late_samples"], "late_pct": 100.0 * t["late_samples"] / log.samples,
            "p99_late_ms": t["p99_late_ms"], "max_late_ms": t["max_late_ms"],
            "over_1_period": int(np.count_nonzero(late > 1.0 / rate)),
            "p99_compute_ms": t["p99_compute_ms"], "max_compute_ms": t["max_compute_ms"],
            "median_compute_ms": float(np.median(log.compute) * 1e3),
            "cpu_pct": 100.0 * log.info["cpu_s"] / wall, "caught_at": log.metrics["caught_at"],
            "scheduling": log.info["scheduling"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rates", type=float, nargs="+", default=[500.0, 1000.0])
    ap.add_argument("--spin", type=float, default=0.0, help="spin margin of the wall clock [s] "
                    "(default 0: sleep only, as furuta run)")
    ap.add_argument("--rt-priority", type=int, default=0, metavar="N",
                    help="SCHED_FIFO priority and locked memory, as furuta run --rt-priority")
    ap.add_argument("--controller", action="append", metavar="NAME",
                    help="the controller (repeatable: each in turn; default tecs+lqr)")
    ap.add_argument("--compare", action="store_true",
                    help="each rate twice, at normal scheduling and at --rt-priority (default 50)")
    args = ap.parse_args()
    names = args.controller or ["tecs+lqr"]
    if args.compare and not args.rt_priority:
        args.rt_priority = 50
    print(f"machine: {machine()}")
    print(f"wall clock: sleep, then spin the last {args.spin * 1e3:g} ms; {args.seconds:g} s "
          f"virtual runs ({', '.join(names)}, realistic qube-servo-2)")
    _, sensors = apply_fidelity(furuta.Params(), "realistic")
    ctrls = {(name, rate): controller(name, rate, sensors) for name in names
             for rate in args.rates}  # every plan made before any loop
    for name in names:  # load the compiled code first
        one_run(args.rates[0], 0.2, args.spin, ctrl=ctrls[name, args.rates[0]])
    priorities = (0, args.rt_priority) if args.compare else (args.rt_priority,)
    for rate in args.rates:
        for name in names:
            for prio in priorities:
                before = load()
                r = one_run(rate, args.seconds, args.spin, prio, ctrl=ctrls[name, rate])
                report(name, rate, r, before)


def report(name: str, rate: float, r: dict, before: str) -> None:
    print(f"{name:>15} {rate:6g} Hz, {r['scheduling']}: {r['samples']} samples ({r['stop']}); "
          f"late {r['late']} ({r['late_pct']:.3f} %, target <= 0.1 %), "
          f"{r['over_1_period']} over a whole period; lateness p99 "
          f"{r['p99_late_ms']:.3f} ms, max {r['max_late_ms']:.2f} ms; compute median "
          f"{r['median_compute_ms']:.3f} ms, p99 {r['p99_compute_ms']:.3f} ms (target "
          f"<= 0.2 ms), max {r['max_compute_ms']:.2f} ms; CPU {r['cpu_pct']:.0f} % of "
          f"a core; caught at {r['caught_at']}; load average {before} -> {load()}")


if __name__ == "__main__":
    main()
