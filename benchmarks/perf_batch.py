"""Where the one-thread batch kernel spends its time, by machine instruction (Linux ``perf``).

    python benchmarks/perf_batch.py [--runs 1024] [--t-final 5] [--repeats 4] [--top 6]

``perf record`` samples this process (software clock, 4 kHz) while it runs the batch of
``benchmarks/inline.py`` (TECS+LQR, ideal sensors, 1 kHz) on one thread.  perf cannot name
numba's JIT code, so the samples in anonymous executable memory are grouped by 4 KiB page,
and the hottest pages are read from this process's memory and disassembled with ``objdump``:
each line shown is an instruction with at least 1 % of its page's samples.  The page holding
numba's ``NRT_incref``/``NRT_decref`` (two tiny functions: ``test %rdi,%rdi`` then an atomic
add) is marked; its share of all samples is the cost of reference counting (docs/startup.md:
22 % before the hot functions were compiled without it, none after).

Needs ``perf`` (linux-tools) allowed to sample this process (``kernel.perf_event_paranoid`` at
most 2) and ``objdump`` (binutils).  A development tool, not a test: the figures depend on the
machine.
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import os
import re
import signal
import subprocess
import tempfile
import time

import numpy as np

from furuta import Params
from furuta.control.feedback_linearization import controller_model
from furuta.control.registry import build_controller
from furuta.plant.dynamics import plant_array
from furuta.sim import batch
from furuta.sim.sensors import IDEAL
from furuta.sim.threads import limit_threads


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1024)
    ap.add_argument("--t-final", type=float, default=5.0)
    ap.add_argument("--repeats", type=int, default=4)
    ap.add_argument("--top", type=int, default=6, help="pages to disassemble")
    args = ap.parse_args()
    p = plant_array(Params())
    c = build_controller("tecs+lqr", controller_model(p)).pack()
    s = IDEAL.pack()
    x0 = np.zeros((args.runs, 4))
    x0[:, 1] = np.random.default_rng(0).uniform(-0.3, 0.3, args.runs)
    batch.run_batch(x0[:2], p, c, s, t_final=0.01)  # compiled or loaded before sampling
    data = os.path.join(tempfile.mkdtemp(prefix="furuta-perf-"), "perf.data")
    rec = subprocess.Popen(["perf", "record", "-e", "cpu-clock", "-F", "4000", "-p",
                            str(os.getpid()), "-o", data], stderr=subprocess.DEVNULL)
    time.sleep(1.0)  # perf attaches
    with limit_threads(1):
        t0 = time.perf_counter()
        for _ in range(args.repeats):
            batch.run_batch(x0, p, c, s, t_final=args.t_final)
        dt = time.perf_counter() - t0
    rec.send_signal(signal.SIGINT)
    rec.wait()
    steps = args.repeats * args.runs * round(args.t_final * 1000)
    print(f"{steps / dt:.3g} steps/s on one thread while sampled")
    out = subprocess.run(["perf", "script", "-i", data, "-F", "ip,dso"], capture_output=True,
                         text=True, check=True).stdout
    pages: collections.Counter = collections.Counter()
    ips: collections.Counter = collections.Counter()
    total = 0
    for line in out.splitlines():
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        total += 1
        if "perf-" in parts[1] or "[unknown]" in parts[1]:  # anonymous memory: JIT code
            ip = int(parts[0], 16)
            pages[ip >> 12] += 1
            ips[ip] += 1
    print(f"{total} samples, {sum(pages.values())} in JIT code")
    for page, count in pages.most_common(args.top):
        base = page << 12
        with tempfile.NamedTemporaryFile(suffix=".bin") as f:
            f.write(ctypes.string_at(base, 4096))
            f.flush()
            dis = subprocess.run(["objdump", "-D", "-b", "binary", "-m", "i386:x86-64",
                                  "--adjust-vma", hex(base), f.name], capture_output=True,
                                 text=True, check=True).stdout
        hot = [(ips[a], line) for line in dis.splitlines()
               if (m := re.match(r"\s*([0-9a-f]+):", line))
               and ips.get(a := int(m.group(1), 16), 0) > 0.01 * count]
        refcount = any("lock" in line for _, line in hot) or (
            len(hot) <= 4 and any(line.rstrip().endswith("ret") for _, line in hot))
        label = "  (reference counting: NRT_incref/NRT_decref)" if refcount else ""
        print(f"\npage {base:#x}: {count} samples, {100 * count / total:.1f} %{label}")
        for n, line in hot:
            print(f"{n:7d} {line.strip()}")


if __name__ == "__main__":
    main()
