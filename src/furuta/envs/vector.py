"""The vector environments: ``num_envs`` lanes of the compiled kernel in one call per step.

``gymnasium.make_vec("furuta/SwingUp-v0", num_envs=N)`` builds a :class:`SwingUpVectorEnv`
through the ``vector_entry_point`` of the registration: no Python copies of the single
environment, one kernel call per step for all lanes (two threads from
:data:`furuta.envs.lanes.PARALLEL_FROM` lanes on).  Lane ``i`` is bit-for-bit the single
environment reset with the same seed (``reset(seed=s)`` seeds lane ``i`` with ``s + i``, as
Gymnasium's ``SyncVectorEnv`` does) and fed the same actions.

Autoreset (https://farama.org/Vector-Autoreset-Mode): ``NEXT_STEP`` (the default, as
Gymnasium's own vector environments) resets a finished lane on the following ``step``, whose
action for that lane is ignored and whose reward is 0; ``SAME_STEP`` resets it within the step
that ended it and returns the final observation and info in ``info["final_obs"]`` and
``info["final_info"]``; ``DISABLED`` leaves it to ``reset(options={"reset_mask": mask})``.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from furuta.envs.config import EnvOptionError, check_states, make_config
from furuta.envs.core import BalanceEnv, SwingUpEnv, task_options
from furuta.envs.kernel import (
    IO_ACT,
    IO_E,
    IO_K,
    IO_MODE,
    IO_REW,
    IO_T,
    IO_V,
    L_Y,
    STEP,
    step_results,
)
from furuta.envs.lanes import Lanes
from furuta.envs.render import frame

#: the per-step info of a vector environment: key and slot of the exchange
_INFO_SLOTS = (("t", IO_T), ("voltage", IO_V), ("energy", IO_E), ("step", IO_K))
# the rows step_results copies at once: the reward, then the info's slots but the count
assert [IO_REW, IO_T, IO_V, IO_E] == list(range(IO_REW, IO_E + 1))


class FurutaVectorEnv(VectorEnv):
    """``num_envs`` lanes of the environment (module docstring; the options are those of
    :class:`furuta.envs.core.FurutaEnv`, plus ``autoreset_mode``)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50,
                "autoreset_mode": AutoresetMode.NEXT_STEP}
    SINGLE = SwingUpEnv

    def __init__(self, num_envs: int = 1, *, autoreset_mode=AutoresetMode.NEXT_STEP,
                 render_mode: str | None = None, plant=None, preset=None, fidelity=None,
                 sensors=None, rate=None, v_max=None, t_final=None, arm_limit=None,
                 fall_limit=None, reward=None, randomize=None, init=None, **unknown):
        if isinstance(num_envs, bool) or not isinstance(num_envs, int | np.integer) or \
                num_envs < 1:
            raise EnvOptionError(f"option num_envs must be a positive integer, got "
                                 f"{num_envs!r}")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise EnvOptionError(f"option autoreset_mode: unknown mode {autoreset_mode!r}; "
                                 "choose from " + ", ".join(m.value for m in AutoresetMode)
                                 ) from None
        if render_mode == "human":
            raise EnvOptionError("option render_mode: the vector environment renders "
                                 "rgb_array frames only")
        given = dict(plant=plant, preset=preset, fidelity=fidelity, sensors=sensors, rate=rate,
                     v_max=v_max, t_final=t_final, arm_limit=arm_limit, fall_limit=fall_limit,
                     reward=reward, randomize=randomize, init=init)
        self.config = make_config(**task_options(self.SINGLE.TASK, given, unknown,
                                                 render_mode))
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.autoreset_mode = mode
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        high = self.config.observation_high()
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._lanes = Lanes(self.config, self.num_envs)
        self._generators: list[np.random.Generator | None] = [None] * self.num_envs
        self._done = np.zeros(self.num_envs, dtype=np.bool_)
        self._ended = np.flatnonzero(self._done)  # the lanes in _done
        self._ready = False

    # -- the Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed=None, options: dict | None = None):
        n = self.num_envs
        if seed is None:
            seeds = [None] * n
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise EnvOptionError(f"reset: {len(seeds)} seeds for {n} environments")
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        state = options.pop("state", None)
        if options:
            raise EnvOptionError(f"unknown reset option {sorted(options)[0]!r}; the reset "
                                 "options are: reset_mask, state")
        if mask is None:
            mask = np.ones(n, dtype=np.bool_)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_:
                raise EnvOptionError(f"reset option reset_mask must be a bool array of shape "
                                     f"({n},)")
        states = None if state is None else check_states(state, n)
        lanes = self._lanes
        lanes.set_skip()
        todo = np.flatnonzero(mask)
        gens = self._generators
        for i in todo:
            if seeds[i] is not None or gens[i] is None:
                gens[i] = seeding.np_random(seeds[i])[0]
        lanes.prepare_resets(todo, [gens[i] for i in todo],
                             None if states is None else states[todo])
        lanes.run()
        lanes.io[IO_MODE] = STEP  # the lanes not reset were skipped
        self._done[mask] = False
        self._ended = np.flatnonzero(self._done)
        self._ready = True
        return lanes.observations(), self._info(mask)

    def step(self, actions):
        lanes = self._lanes
        io, n = lanes.io, self.num_envs
        if not self._ready:
            raise EnvOptionError("call reset() before step()")
        a = actions if type(actions) is np.ndarray and actions.dtype.kind == "f" else \
            np.asarray(actions, dtype=np.float64)
        if a.size != n:
            raise ValueError(f"actions must have shape ({n}, 1), got {a.shape}")
        a = a.reshape(n)
        if not np.isfinite(a).all():
            raise ValueError(f"actions must be finite; lanes {np.flatnonzero(~np.isfinite(a))}"
                             " are not")
        mode = self.autoreset_mode
        io[IO_ACT] = a  # float32 actions become float64 here; every lane is in STEP mode
        ended = self._ended
        if ended.size:
            if mode == AutoresetMode.NEXT_STEP:
                gens = self._generators
                lanes.prepare_resets(ended, [gens[i] for i in ended])
            elif mode == AutoresetMode.DISABLED:
                raise EnvOptionError(f"lanes {ended} have ended: reset them with "
                                     "reset(options={'reset_mask': mask})")
        lanes.run()
        results = step_results(io, lanes.obs)  # the new arrays, in one compiled call
        obs, out, _, term, trunc, done, ended, _ = results
        rew = out[0]
        same = mode == AutoresetMode.SAME_STEP
        info = self._info(None, None if same else done, results)
        if same and ended.size:
            final = np.empty(n, dtype=object)  # None but where a lane ended
            for i, row in zip(ended, obs[ended], strict=True):
                final[i] = row
            info["final_obs"], info["_final_obs"] = final, done.copy()
            info["final_info"] = self._info(done, done)  # fresh arrays: its masks differ
            info["_final_info"] = done.copy()
            lanes.set_skip()
            gens = self._generators
            lanes.prepare_resets(ended, [gens[i] for i in ended])
            lanes.run()
            io[IO_MODE] = STEP
            obs[ended] = lanes.obs[ended]
            self._done[:] = False
            self._ended = ended[:0]
        else:
            self._done, self._ended = done, ended
        return obs, rew, term, trunc, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        x, io, v_max = self._lanes.x, self._lanes.io, self.config.v_max
        return tuple(frame(x[0, i], x[1, i], io[IO_V, i], v_max, p.Lr, p.Lp)
                     for i, p in enumerate(self._lanes.params))

    # -- the state, for tests and tools ------------------------------------------------------------
    @property
    def states(self) -> np.ndarray:
        """The true states of the lanes, ``(num_envs, 4)``."""
        return self._lanes.x.T.copy()

    @property
    def measurements(self) -> np.ndarray:
        """What the sensors measured at each lane's last sample, ``(num_envs, 4)``."""
        return self._lanes.L[:, L_Y:L_Y + 4].copy()

    def _info(self, mask: np.ndarray | None, done: np.ndarray | None = None,
              results: tuple | None = None) -> dict:
        """Gymnasium's vector info: each key with its ``_key`` mask (``mask``; None: every
        lane), and with ``done`` (this step's ends) ``metrics`` for the lanes that ended;
        ``results``: :func:`~furuta.envs.kernel.step_results` of this step, if the caller has
        them (their arrays go into the info, so a caller with a ``mask`` passes fresh ones)."""
        lanes = self._lanes
        if results is None:
            results = step_results(lanes.io, lanes.obs)
        _, values, k, _, _, _, ended, masks = results
        if mask is not None:
            masks[:] = mask
        out = {}
        for r, (key, slot) in enumerate(_INFO_SLOTS):
            out[key] = k if slot == IO_K else values[slot - IO_REW]
            out["_" + key] = masks[r]
        if done is None:
            return out
        if ended.size:
            met = np.empty(self.num_envs, dtype=object)  # None but where a lane ended
            for i, m in zip(ended, self._lanes.metrics_of(ended), strict=True):
                met[i] = m
            out["metrics"], out["_metrics"] = met, done.copy()
        return out


class SwingUpVectorEnv(FurutaVectorEnv):
    """``furuta/SwingUp-v0`` as a vector environment."""

    SINGLE = SwingUpEnv


class BalanceVectorEnv(FurutaVectorEnv):
    """``furuta/Balance-v0`` as a vector environment."""

    SINGLE = BalanceEnv
