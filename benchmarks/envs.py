"""Benchmark (not a test) of the Gymnasium environments: environment steps per second.

    python benchmarks/envs.py                  # all figures, about a minute after compilation
    python benchmarks/envs.py --seconds 1 --lanes 256

Figures, each the best of ``--repeats`` timed runs of about ``--seconds`` each, random actions
drawn beforehand (uniform in [-1, 1]; a lane that ends is reset as the environment does):

* ``single``: ``furuta/SwingUp-v0`` stepped directly (``env.unwrapped``), and through
  ``gymnasium.make``'s wrappers; Gymnasium's ``Pendulum-v1`` the same two ways for scale
  (target: at least 100 000 steps/s for the single environment);
* ``vector``: ``gymnasium.make_vec("furuta/SwingUp-v0", num_envs=--lanes)`` at 100 Hz (ten RK4
  steps per env step), ideal plant, on all numba threads and on one (target on 2 cores: at least
  1e6 env steps/s with 1024 lanes); then with ``fidelity="realistic", randomize=True``
  (Coulomb friction: a libm ``tanh`` per joint and RK4 stage, no SIMD);
* ``per call``: for the ideal vector environment on one thread, the CPU time of one call of the
  compiled kernel (every lane stepping) and of one whole ``step`` with random actions, best of
  5 (the steadiest figures on a shared machine: they count only this process's time on a core);
* ``sb3``: the stable-baselines3 adapter, if stable-baselines3 is installed.

Each figure is given per second of wall time and per second of the process's CPU time (the
threads' CPU time added up). The machine, its load average before and after and the thread
count are printed with them: on a shared machine the load of other work changes the wall-time
figures most.  On a CPU with AVX-512 the RK4 loop uses 512-bit vectors
(``furuta._jit.prefer_wide_vectors``, docs/envs.md#speed).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numba
import numpy as np

import furuta
import furuta.envs  # noqa: F401  (registers the environments)
from furuta.studies.bench import load_average, machine_line


def machine() -> str:
    return machine_line(numba=numba.__version__, gymnasium=gym.__version__,
                        furuta=furuta.__version__)


def load() -> str:
    return load_average()


def best_rate(run, seconds: float, repeats: int) -> tuple[float, float]:
    """Steps per second of wall time and per second of this process's CPU time of ``run(n)``
    (which takes ``n`` steps), best of ``repeats``.  On a machine shared with other work the
    CPU-time figure is the steadier one (time spent waiting for a core is not counted)."""
    run(10)  # warm-up: compiled code loaded, caches filled
    n = 100
    while True:  # a run of about ``seconds``
        t0 = time.perf_counter()
        run(n)
        dt = time.perf_counter() - t0
        if dt > 0.2 * seconds or n > 10**8:
            n = max(1, int(n * seconds / dt))
            break
        n *= 4
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        steps = run(n)
        wall.append(steps / (time.perf_counter() - t0))
        cpu.append(steps / max(time.process_time() - c0, 1e-9))
    return max(wall), max(cpu)


def line(label: str, rates: tuple[float, float]) -> None:
    print(f"  {label:<52} {rates[0]:>12.0f} {rates[1]:>12.0f}")


def single(env, actions):
    k = [0]
    env.reset(seed=0)

    def run(n):
        i = k[0]
        for _ in range(n):
            _, _, term, trunc, _ = env.step(actions[i])
            i = (i + 1) % len(actions)
            if term or trunc:
                env.reset()
        k[0] = i
        return n

    return run


def single_sampled(env):
    env.reset(seed=0)
    env.action_space.seed(0)

    def run(n):
        for _ in range(n):
            _, _, term, trunc, _ = env.step(env.action_space.sample())
            if term or trunc:
                env.reset()
        return n

    return run


def vector(envs, actions):
    k = [0]
    envs.reset(seed=0)

    def run(n):
        i = k[0]
        for _ in range(n):
            envs.step(actions[i])
            i = (i + 1) % len(actions)
        k[0] = i
        return n * envs.num_envs

    return run


def per_call(envs, actions, repeats: int = 5, calls: int = 200) -> tuple[float, float]:
    """CPU seconds of one kernel call with every lane stepping, and of one ``step``."""
    from furuta.envs.kernel import IO_ACT, IO_MODE, STEP

    lanes = envs.unwrapped._lanes  # noqa: SLF001 -- the kernel alone, for the breakdown
    envs.reset(seed=0)
    kernel = step = float("inf")
    for _ in range(repeats):
        lanes.io[IO_ACT] = 0.0
        c0 = time.process_time()
        for _ in range(calls):
            lanes.io[IO_MODE] = STEP
            lanes.run()
        kernel = min(kernel, (time.process_time() - c0) / calls)
    envs.reset(seed=0)
    for _ in range(repeats):
        c0 = time.process_time()
        for i in range(calls):
            envs.step(actions[i % len(actions)])
        step = min(step, (time.process_time() - c0) / calls)
    return kernel, step


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=2.0, help="length of one timed run [s]")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per figure (best kept)")
    ap.add_argument("--lanes", type=int, default=1024, help="lanes of the vector environment")
    ap.add_argument("--skip-sb3", action="store_true", help="not the stable-baselines3 figure")
    args = ap.parse_args(argv)
    print(machine())
    print(f"load average before: {load()}; numba threads: {numba.get_num_threads()}")
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (4096, 1)).astype(np.float32)
    sec, rep = args.seconds, args.repeats

    t0 = time.perf_counter()
    gym.make("furuta/SwingUp-v0").reset(seed=0)
    gym.make_vec("furuta/SwingUp-v0", num_envs=2).reset(seed=0)
    print(f"first reset (compiled code loaded or compiled): {time.perf_counter() - t0:.1f} s")

    print(f"\n{'single environment, random actions [steps/s]':<54} {'wall':>12} "
          f"{'per CPU-s':>12}")
    for name, scale in (("furuta/SwingUp-v0", 1.0), ("Pendulum-v1", 2.0)):
        line(f"{name}, unwrapped", best_rate(single(gym.make(name).unwrapped, scale * acts),
                                             sec, rep))
        line(f"{name}, gym.make", best_rate(single(gym.make(name), scale * acts), sec, rep))
        line(f"{name}, gym.make + action_space.sample()",
             best_rate(single_sampled(gym.make(name)), sec, rep))

    n = args.lanes
    print(f"\n{f'vector environment, {n} lanes, 100 Hz [env steps/s]':<54} {'wall':>12} "
          f"{'per CPU-s':>12}")
    vacts = rng.uniform(-1, 1, (64, n, 1)).astype(np.float32)
    threads = numba.get_num_threads()
    for label, kw in (("ideal", {}), ("realistic, randomized", {"fidelity": "realistic",
                                                               "randomize": True})):
        for t in sorted({threads, 1}, reverse=True):
            numba.set_num_threads(t)
            envs = gym.make_vec("furuta/SwingUp-v0", num_envs=n, **kw)
            rate = best_rate(vector(envs, vacts), sec, rep)
            line(f"{label}, {t} thread{'s' if t > 1 else ''}", rate)
        numba.set_num_threads(threads)
    numba.set_num_threads(1)
    kernel, step = per_call(gym.make_vec("furuta/SwingUp-v0", num_envs=n), vacts)
    numba.set_num_threads(threads)
    print(f"  per call, ideal, 1 thread: kernel {kernel * 1e3:.3f} ms, whole step "
          f"{step * 1e3:.3f} ms (CPU time, best of 5)")

    if not args.skip_sb3:
        try:
            from furuta.envs.sb3 import FurutaSB3VecEnv  # stable-baselines3 is optional
        except ImportError:
            print("\nsb3: stable-baselines3 is not installed (pip install furuta[rl])")
        else:
            venv = FurutaSB3VecEnv("furuta/SwingUp-v0", num_envs=n, seed=0)
            venv.reset()

            def run_sb3(k):
                for i in range(k):
                    venv.step(vacts[i % len(vacts)])
                return k * n

            print()
            line(f"sb3 VecEnv adapter, {n} lanes [env steps/s]", best_rate(run_sb3, sec, rep))
    print(f"\nload average after: {load()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
