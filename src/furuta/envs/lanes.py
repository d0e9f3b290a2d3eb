"""A bank of lanes: the arrays the compiled kernel reads and writes, and the calls into it.

:class:`Lanes` holds ``n`` lanes in three ``float64`` blocks, each value in one of them
(:mod:`furuta.envs.kernel`): the plants, one column per lane; what each lane keeps for its
sensors, noise, delay line and metrics, one row per lane (:data:`~furuta.envs.kernel.LANE`);
and what the caller exchanges with the kernel, the true states included, one contiguous row per
slot (:data:`~furuta.envs.kernel.IO`: mode, action, observation, reward, ...).  A kernel call
passes the same arrays at every step whatever the number of lanes: nothing is allocated or
copied for it.  The caller holds one numpy generator per lane, seeded by ``reset(seed=...)`` as
Gymnasium seeds an environment, from which :meth:`Lanes.prepare_resets` draws the lanes' starts.
The single environment is a bank of one lane, the vector environment a bank of ``num_envs``;
both go through :meth:`Lanes.prepare_resets` and the same kernel, so their lanes compute the
same.
"""

from __future__ import annotations

import numpy as np

from furuta._compiling import first_call
from furuta.envs.config import EnvConfig, draw_lanes
from furuta.envs.kernel import (
    CFG,
    IO_ACT,
    IO_AD,
    IO_CAUGHT,
    IO_E,
    IO_K,
    IO_MODE,
    IO_OBS,
    IO_REW,
    IO_T,
    IO_TERM,
    IO_TH,
    IO_TRUNC,
    IO_UP,
    IO_V,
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


class Lanes:
    """``n`` lanes of one environment configuration (module docstring)."""

    def __init__(self, config: EnvConfig, n: int):
        self.config = config
        self.cfg = config.cfg
        self.n = n
        self.P = np.empty((config.plant_array.shape[0], n))
        self.P[:] = config.plant_array[:, None]
        self.L = np.zeros((n, N_LANE))
        self.rng = self.L.view(np.uint64)[:, L_RNG]
        self.io = np.zeros((N_IO, n))
        #: the true states, ``(4, n)`` (rows theta, alpha, theta', alpha'): a view of ``io``
        self.x = self.io[IO_TH:IO_AD + 1]
        self.params = [config.params] * n
        self.catch = float(config.cfg[CFG.at.catch])
        groups = min(num_threads(), max(1, n // 16)) if n >= PARALLEL_FROM else 1
        cuts = np.linspace(0, n, groups + 1).round().astype(np.int64)
        self.groups = [(int(a), int(b)) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
        #: one scratch block per group (groups run in parallel threads)
        self.scratch = [scratch() for _ in self.groups]

    # -- the kernel ---------------------------------------------------------------------------
    def run(self) -> int:
        """One step of every lane with the modes and actions set (groups of lanes in parallel
        threads, the first on this one); returns the number of non-finite actions."""
        P, L, cfg, io, groups = self.P, self.L, self.cfg, self.io, self.groups
        with first_call("the environment kernel", kernel=env_lanes):
            if len(groups) == 1:
                return env_lanes(0, self.n, P, L, cfg, io, self.scratch[0])
            return sum(run_parts(env_lanes, [(lo, hi, P, L, cfg, io, S) for (lo, hi), S
                                             in zip(groups, self.scratch, strict=True)]))

    def prepare_resets(self, lanes, generators, states=None) -> None:
        """Draw the starts of lanes ``lanes`` (indices), lane ``lanes[k]`` from
        ``generators[k]`` (:func:`~furuta.envs.config.draw_lanes`; ``states``: their given
        starts, checked), and mark them for a reset."""
        plants, x0, noise, params = draw_lanes(self.config, generators, states)
        io = self.io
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
        return self.io[IO_OBS:IO_OBS + 6].T.astype(np.float32, order="C")

    def observation(self, i: int) -> np.ndarray:
        return self.io[IO_OBS:IO_OBS + 6, i].astype(np.float32)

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

