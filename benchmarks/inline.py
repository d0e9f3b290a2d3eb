"""Throughput of the two inline modes (``FURUTA_INLINE=llvm`` and ``ir``), and optionally of
an older source tree, in alternating fresh processes (docs/startup.md): the one-thread batch
(steps/s) and the single compiled run (``single_run_ms``: a 15 s TECS+LQR run at 1 kHz with
its trajectory recorded, best of 20).

    python benchmarks/inline.py [--rounds 8] [--baseline DIR]

This VM's timings vary by about 20 % from run to run, so each build runs ``--rounds`` times,
alternating, and the median and best are printed.  The first round of a mode that has never
compiled on this machine includes its compilation and is not counted.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from pathlib import Path

#: what each process measures: best of 5 batches of 1024 runs x 5 s, TECS+LQR, 1 kHz, one
#: thread; then the best of 20 single runs through ``furuta.simulate``'s compiled kernel
PROBE = r"""
import time
import numpy as np
import numba
from furuta import Params
from furuta.control.feedback_linearization import controller_model
from furuta.control.registry import build_controller
from furuta.plant.dynamics import plant_array
from furuta.sim.batch import run_batch
from furuta.sim.sensors import IDEAL
numba.set_num_threads(1)
try:
    from furuta.sim.threads import limit_threads
except ImportError:  # a tree from before furuta.sim.threads: numba's own thread count
    import contextlib
    limit_threads = lambda n: contextlib.nullcontext()
p = plant_array(Params())
c = build_controller("tecs+lqr", controller_model(p)).pack()
s = IDEAL.pack()
n = 1024
x0 = np.zeros((n, 4))
x0[:, 1] = np.random.default_rng(0).uniform(-0.3, 0.3, n)
run_batch(x0[:2], p, c, s, t_final=0.01)
best = float("inf")
with limit_threads(1):
    for _ in range(5):
        t0 = time.perf_counter()
        run_batch(x0, p, c, s, t_final=5.0)
        best = min(best, time.perf_counter() - t0)
from furuta.sim.loop import run_kernel
from furuta.sim.metrics import N_MET
from furuta.sim.sensors import make_rng
m = 15000
bufs = (np.zeros(m + 1), np.zeros((m + 1, 4)), np.zeros(m + 1), np.zeros(m + 1, dtype=np.int64))
met = np.zeros(N_MET)
x1 = np.array([0.0, 0.1, 0.0, 0.0])
run_kernel(x1, p, c, s, 1e-3, m, 1, make_rng(0), True, *bufs, met)
single = float("inf")
for _ in range(20):
    t0 = time.perf_counter()
    run_kernel(x1, p, c, s, 1e-3, m, 1, make_rng(0), True, *bufs, met)
    single = min(single, time.perf_counter() - t0)
print(n * 5000 / best, single * 1e3)
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--baseline", help="an older furuta source tree (its src goes on PYTHONPATH)")
    args = ap.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "FURUTA_INLINE"}
    builds = {"llvm (default)": {**env, "FURUTA_INLINE": "llvm"},
              "ir": {**env, "FURUTA_INLINE": "ir"}}
    if args.baseline:
        src = Path(args.baseline).resolve() / "src"
        builds["baseline"] = {**env, "PYTHONPATH": str(src)}
    figures: dict[str, list[float]] = {b: [] for b in builds}
    singles: dict[str, list[float]] = {b: [] for b in builds}
    for r in range(args.rounds + 1):
        for b, benv in builds.items():
            out = subprocess.run([sys.executable, "-c", PROBE], env=benv, capture_output=True,
                                 text=True, check=True)
            if r:  # round 0 warms (or fills) each build's cache
                batch, single = (float(v) for v in out.stdout.split())
                figures[b].append(batch)
                singles[b].append(single)
        print(f"round {r}/{args.rounds}", file=sys.stderr)
    for b, v in figures.items():
        print(f"{b:16s} batch median {statistics.median(v):.3g} steps/s, best {max(v):.3g} "
              f"(one thread); single run median {statistics.median(singles[b]):.2f} ms, best "
              f"{min(singles[b]):.2f} ms ({len(v)} rounds)")


if __name__ == "__main__":
    main()
