"""stable-baselines3 and a learned controller: the history environment as an SB3 ``VecEnv``,
and a trained actor's weights for a policy file (``pip install furuta[rl]``).

:class:`HistorySB3VecEnv` gives :class:`furuta.envs.history.HistoryVectorEnv` the ``VecEnv``
API of stable-baselines3 (as :class:`furuta.envs.sb3.FurutaSB3VecEnv` does for the plain vector
environment).  :func:`actor_layers` reads the deterministic actor of a SAC or TQC model (the
mean, squashed by tanh) as ``(W, b)`` pairs, the layers that
:func:`furuta.control.policy.save_policy` writes.  This module imports stable-baselines3;
``furuta.envs`` itself does not.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from furuta.envs.history import HistoryVectorEnv


class HistorySB3VecEnv(VecEnv):
    """``env`` with stable-baselines3's ``VecEnv`` API; ``seed`` seeds its first reset."""

    def __init__(self, env: HistoryVectorEnv, seed: int | None = None):
        self.env, self._first_seed = env, seed
        self._a = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self):
        obs, _ = self.env.reset(seed=self._first_seed)
        self._first_seed = None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._a = actions

    def step_wait(self):
        obs, r, te, tr, info = self.env.step(self._a)
        done = te | tr
        infos = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i] = {"terminal_observation": info["final_obs"][i],
                        "TimeLimit.truncated": bool(tr[i] and not te[i]),
                        "metrics": info["metrics"][i]}
        return obs, r.astype(np.float32), done, infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name: str, indices=None) -> list:
        return [getattr(self.env, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name: str, value, indices=None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list:
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


def actor_layers(model) -> list[tuple[np.ndarray, np.ndarray]]:
    """The deterministic actor of ``model`` (SAC or TQC with an MLP policy and ReLU, the
    default ``activation_fn``) as ``(W, b)`` pairs, ``W`` of shape ``(out, in)``: ReLU between
    them, tanh after the last."""
    actor = model.policy.actor
    if not hasattr(actor, "mu") or getattr(actor, "use_sde", False):
        raise ValueError("actor_layers reads SAC or TQC actors without gSDE")
    mods = [m for m in actor.latent_pi if hasattr(m, "weight")] + [actor.mu]
    return [(m.weight.detach().cpu().numpy().copy(), m.bias.detach().cpu().numpy().copy())
            for m in mods]
