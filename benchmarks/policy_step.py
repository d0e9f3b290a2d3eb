"""Benchmark (not a test): one step of a learned policy from Python, numpy forward pass.

    python benchmarks/policy_step.py                     # the shipped policy
    python benchmarks/policy_step.py --policy FILE --steps 20000

Times :meth:`furuta.control.policy.PolicyController.step` on measurements of a recorded-like
swing (random angles and velocities drawn beforehand): the observation from the history, the
forward pass, the history update.  Prints the median and the 99th percentile per step in
microseconds (target: <= 50 us, so it fits in a 500 Hz loop), with the machine and its load.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from furuta.control.policy import PolicyController
from furuta.studies.bench import load_average, machine_line


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--policy", default=None, help="a policy file (default: the shipped one)")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    ctrl = PolicyController(args.policy)
    rng = np.random.default_rng(0)
    ys = np.column_stack([rng.uniform(-1, 1, args.steps), rng.uniform(-np.pi, np.pi, args.steps),
                          rng.uniform(-20, 20, args.steps), rng.uniform(-30, 30, args.steps)])
    print(machine_line(), "load", load_average())
    per = []
    for _ in range(args.repeats):
        ctrl.reset()
        dt = np.empty(args.steps)
        for k in range(args.steps):
            t0 = time.perf_counter()
            ctrl.step(k * 0.01, ys[k])
            dt[k] = time.perf_counter() - t0
        per.append(dt)
    dt = np.concatenate(per) * 1e6
    print(f"policy {ctrl.path.name} ({ctrl.layout}, {ctrl.rate:g} Hz): step median "
          f"{np.median(dt):.1f} us, p99 {np.percentile(dt, 99):.1f} us over {dt.size} steps")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
