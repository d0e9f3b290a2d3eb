"""Benchmark (not a test): ``furuta reproduce`` in two processes against one, whole process.

    python benchmarks/reproduce_jobs.py               # 2 alternating rounds, about 8 minutes
    python benchmarks/reproduce_jobs.py --rounds 1 --quick

Each round runs ``furuta reproduce --jobs 2`` and then ``--jobs 1``, each first on a fresh empty
compiled-code cache (a temporary ``XDG_CACHE_HOME``: every kernel is compiled) and then again on
that cache (warm).  Alternating the two modes lets both see the same machine load; the load
average is printed with each row.  At the end the outputs of the two modes are compared file by
file (``report.html`` without its table of this run's timings, the one part that differs).
"""

from __future__ import annotations

import argparse
import re
import shutil
import tempfile
from pathlib import Path

from furuta.studies.bench import load_average, machine_line
from furuta.studies.startup import furuta_command, timed, user_environment


def comparable(folder: Path) -> dict[str, bytes]:
    out = {}
    for f in sorted(folder.iterdir()):
        data = f.read_bytes()
        if f.name == "report.html":
            data = re.sub(rb"<h2 id='run'>.*", b"", data, flags=re.S)
        out[f.name] = data
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds (default 2)")
    ap.add_argument("--quick", action="store_true", help="furuta reproduce --quick")
    args = ap.parse_args(argv)
    print(machine_line())
    env = user_environment()
    env.pop("NUMBA_CACHE_DIR", None)
    base = furuta_command() + ["reproduce"] + (["--quick"] if args.quick else [])
    print(f"{'round':>5} {'jobs':>4} {'empty cache [s]':>16} {'warm [s]':>9}   load average")
    outs: dict[int, Path] = {}
    with tempfile.TemporaryDirectory(prefix="furuta-bench-") as tmp:
        for r in range(1, args.rounds + 1):
            for jobs in (2, 1):
                cache = Path(tmp) / f"cache-{r}-{jobs}"
                cache.mkdir()
                run_env = {**env, "XDG_CACHE_HOME": str(cache)}
                out = Path(tmp) / f"out-{r}-{jobs}"
                cmd = base + ["--jobs", str(jobs), "--out"]
                cold = timed(cmd + [str(out)], run_env, tmp)
                warm = timed(cmd + [str(out) + "-warm"], run_env, tmp)
                print(f"{r:>5} {jobs:>4} {cold:>16.1f} {warm:>9.1f}   {load_average()}",
                      flush=True)
                outs[jobs] = out
                shutil.rmtree(cache)
        one, two = comparable(outs[1]), comparable(outs[2])
        same = sorted(k for k in one if two.get(k) == one[k])
        differ = sorted(set(one) ^ set(two) | {k for k in one if k in two and one[k] != two[k]})
        print(f"outputs: {len(same)} of {len(one)} files identical"
              + (f"; differ: {', '.join(differ)}" if differ else ""))
    return 0 if not differ else 1


if __name__ == "__main__":
    raise SystemExit(main())
