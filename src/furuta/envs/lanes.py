"""A bank of lanes: the arrays the compiled kernel reads and writes, and the calls into it.

:class:`Lanes` holds ``n`` lanes in four blocks, each value in one of them
(:mod:`furuta.envs.kernel`): the plants, one column per lane; what each lane keeps for its
sensors, noise, delay line and metrics, one row per lane (:data:`~furuta.envs.kernel.LANE`);
what the caller exchanges with the kernel, the true states included, one contiguous row per
slot (:data:`~furuta.envs.kernel.IO`: mode, action, reward, ...); and the observations, one
``float32`` row per lane.  A kernel call passes the same arrays at every step whatever the
number of lanes: nothing is allocated or copied for it.  The caller holds one numpy generator
per lane, seeded by ``reset(seed=...)`` as Gymnasium seeds an environment, from which
:meth:`Lanes.prepare_resets` draws the lanes' starts.  The single environment is a bank of one
lane, the vector environment a bank of ``num_envs``; both go through
:meth:`Lanes.prepare_resets` and the same kernel, so their lanes compute the same.
"""

from __future__ import annotations

import time

import numpy as np

from furuta._compiling import first_call
from furuta.envs.config import EnvConfig, draw_lanes
from furuta.envs.kernel import (
    CFG,
    DRAW,
    IO_ACT,
    IO_AD,
    IO_CAUGHT,
    IO_E,
    IO_K,
    IO_MODE,
    IO_REW,
    IO_T,
    IO_TERM,
    IO_TH,
    IO_TRUNC,
    IO_UP,
    IO_V,
    L_DRAWS,
    L_MET,
    L_RNG,
    L_Y,
    N_IO,
    N_LANE,
    RESET,
    SKIP,
    STEP,
    env_lanes,
    scratch,
)
from furuta.sim.metrics import N_MET, metrics_dict
from furuta.sim.threads import num_threads, run_parts

#: lanes below which a step runs on the calling thread only (handing work to a thread costs
#: more than it saves)
PARALLEL_FROM = 256
#: the cut between two groups of lanes moves in steps of this many lanes (whole SIMD vectors)
CUT_STEP = 16


class Lanes:
    """``n`` lanes of one environment configuration (module docstring)."""

    def __init__(self, config: EnvConfig, n: int):
        self.config = config
        self.cfg = config.cfg
        self.n = n
        self.P = np.empty((config.plant_array.shape[0], n))
        self.P[:] = config.plant_array[:, None]
        self.L = np.zeros((n, N_LANE))
        self.U = self.L.view(np.uint64)  # the lanes' block as uint64 bits
        self.rng = self.U[:, L_RNG]
        self.io = np.zeros((N_IO, n))
        #: the observations, ``(n, 6)`` float32, written by the kernel
        self.obs = np.zeros((n, 6), dtype=np.float32)
        #: the true states, ``(4, n)`` (rows theta, alpha, theta', alpha'): a view of ``io``
        self.x = self.io[IO_TH:IO_AD + 1]
        self.params = [config.params] * n
        self.catch = float(config.cfg[CFG.at.catch])
        groups = min(num_threads(), max(1, n // 16)) if n >= PARALLEL_FROM else 1
        cuts = np.linspace(0, n, groups + 1).round().astype(np.int64)
        self.groups = [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        #: one scratch block per group (groups run in parallel threads)
        self.scratch = [scratch() for _ in self.groups]
        #: the kernel's arguments of a one-group call
        self.args = (0, n, self.P, self.L, self.cfg, self.io, self.obs, self.scratch[0])
        self._cut = float(self.groups[0][1])  # where two groups meet, before rounding
        self._ends: list[float] = []
        self._warm = False

    # -- the kernel ---------------------------------------------------------------------------
    def run(self) -> int:
        """One step of every lane with the modes and actions set (groups of lanes in parallel
        threads, the first on this one); returns the number of non-finite actions."""
        if not self._warm:
            with first_call("the environment kernel", kernel=env_lanes):
                bad = self._run()
            self._warm = True
            return bad
        return self._run()

    def _run(self) -> int:
        groups = self.groups
        if len(groups) == 1:
            return env_lanes(*self.args)
        P, L, cfg, io, O, ends = self.P, self.L, self.cfg, self.io, self.obs, self._ends
        t0 = time.perf_counter()
        bad = sum(run_parts(env_lanes, [(lo, hi, P, L, cfg, io, O, S) for (lo, hi), S
                                        in zip(groups, self.scratch, strict=True)], ends))
        if len(groups) == 2:
            self._balance(ends[0] - t0, ends[1] - ends[0])
        return bad

    def _balance(self, mine: float, lag: float) -> None:
        """Move the cut between two groups so that both end together: this thread's group
        took ``mine`` seconds and the pool's ended ``lag`` seconds after it (the pool's thread
        starts later, and a core may be slower or shared).  Half the lanes of the lag move at a
        time, at most an eighth of them, in whole :data:`CUT_STEP` s; each group keeps at least
        a quarter.  The cut changes when the lanes are computed, not what they compute."""
        (lo, cut), (_, hi) = self.groups
        span = hi - lo
        rate = (cut - lo) / max(mine, 1e-9)  # lanes per second on this thread
        shift = min(max(0.5 * lag * rate, -span / 8), span / 8)
        self._cut = min(max(self._cut + shift, lo + span / 4), hi - span / 4)
        new = int(round(self._cut / CUT_STEP)) * CUT_STEP
        if new != cut:
            self.groups = [(lo, new), (new, hi)]

    def prepare_resets(self, lanes, generators, states=None, *, in_kernel: bool = True
                       ) -> None:
        """Draw the starts of lanes ``lanes`` (indices), lane ``lanes[k]`` from
        ``generators[k]`` (:func:`~furuta.envs.config.draw_lanes`; ``states``: their given
        starts, checked), and mark them for a reset.

        Without given states or a randomized plant, and for PCG64 generators (Gymnasium's),
        only the five raw draws of each lane are taken here and the kernel turns them into the
        same start and noise seed (mode ``DRAW``): two numpy calls for all the lanes instead of
        a dozen.  ``in_kernel=False`` makes them here (the reference, for tests)."""
        io = self.io
        if (in_kernel and states is None and not self.config.randomize and len(generators)
                and all(type(g.bit_generator) is np.random.PCG64 for g in generators)):
            self.U[lanes, L_DRAWS:L_DRAWS + 5] = np.array([g.bit_generator.random_raw(5)
                                                           for g in generators])
            io[IO_MODE, lanes] = DRAW
            return
        plants, x0, noise, params = draw_lanes(self.config, generators, states)
        if plants is not None:
            self.P[:, lanes] = plants.T
            for i, p in zip(lanes, params, strict=True):
                self.params[i] = p
        io[IO_TH:IO_AD + 1, lanes] = x0.T
        self.rng[lanes] = noise
        io[IO_MODE, lanes] = RESET

    def set_step(self, actions) -> None:
        """Mark every lane for a step with ``actions`` (one per lane)."""
        self.io[IO_MODE] = STEP
        self.io[IO_ACT] = actions

    def set_skip(self) -> None:
        self.io[IO_MODE] = SKIP

    # -- reading ---------------------------------------------------------------------------------
    def observations(self) -> np.ndarray:
        """The observations, ``(n, 6)`` float32 (a new array)."""
        return self.obs.copy()

    def observation(self, i: int) -> np.ndarray:
        return self.obs[i].copy()

    def rewards(self) -> np.ndarray:
        return self.io[IO_REW].copy()

    def terminated(self) -> np.ndarray:
        return self.io[IO_TERM] != 0.0

    def truncated(self) -> np.ndarray:
        return self.io[IO_TRUNC] != 0.0

    def state(self, i: int) -> np.ndarray:
        """The true state of lane ``i`` (theta, alpha, theta', alpha')."""
        return self.x[:, i].copy()

    def measurement(self, i: int) -> np.ndarray:
        """What the sensors gave at lane ``i``'s last sample."""
        return self.L[i, L_Y:L_Y + 4].copy()

    def metrics(self, i: int) -> dict:
        return metrics_dict(self.L[i, L_MET:L_MET + N_MET].tolist())

    def metrics_of(self, lanes) -> list[dict]:
        """The metrics of lanes ``lanes`` (indices): one read of their rows, then plain floats."""
        return [metrics_dict(row) for row in self.L[lanes, L_MET:L_MET + N_MET].tolist()]

    def info(self, i: int, done: bool, col: list | None = None) -> dict:
        """The info of lane ``i`` after a step or reset (docs/envs.md#info); ``col`` is its
        column of the exchange as a list, if the caller has read it."""
        if col is None:
            col = self.io[:, i].tolist()
        caught = col[IO_CAUGHT]
        out = {"t": col[IO_T], "voltage": col[IO_V], "energy": col[IO_E],
               "mode": "balance" if col[IO_UP] else "swing",
               "caught_at": None if caught != caught else caught, "step": int(col[IO_K])}
        if done:
            out["metrics"] = self.metrics(i)
        return out

