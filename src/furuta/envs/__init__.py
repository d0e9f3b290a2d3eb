"""Gymnasium environments of the QUBE-Servo: swing-up and balance in simulation, a vector
environment on the compiled lanes, and the real (or virtual) QUBE behind the same API
(docs/envs.md).

Importing this package registers ``furuta/SwingUp-v0``, ``furuta/Balance-v0`` and
``furuta/SwingUpHardware-v0`` with Gymnasium::

    import gymnasium as gym
    import furuta.envs

    env = gym.make("furuta/SwingUp-v0")
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=1024)

The adapter to stable-baselines3 (an optional dependency, ``pip install furuta[rl]``) is
:mod:`furuta.envs.sb3`.
"""

from __future__ import annotations

from furuta import _configure_cache

_configure_cache()  # numba's cache folder, before any compiled function is defined

import gymnasium as gym  # noqa: E402

from furuta.envs.config import REWARDS, EnvOptionError  # noqa: E402
from furuta.envs.core import BalanceEnv, FurutaEnv, SwingUpEnv  # noqa: E402
from furuta.envs.hardware import SwingUpHardwareEnv  # noqa: E402
from furuta.envs.vector import BalanceVectorEnv, FurutaVectorEnv, SwingUpVectorEnv  # noqa: E402

#: the registered environments: id -> (entry point, vector entry point)
ENVIRONMENTS = {
    "furuta/SwingUp-v0": ("furuta.envs.core:SwingUpEnv", "furuta.envs.vector:SwingUpVectorEnv"),
    "furuta/Balance-v0": ("furuta.envs.core:BalanceEnv", "furuta.envs.vector:BalanceVectorEnv"),
    "furuta/SwingUpHardware-v0": ("furuta.envs.hardware:SwingUpHardwareEnv", None),
}


def register() -> None:
    """Register :data:`ENVIRONMENTS` with Gymnasium (once; importing the package does it)."""
    for env_id, (entry, vector_entry) in ENVIRONMENTS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry, vector_entry_point=vector_entry)


register()

__all__ = ["ENVIRONMENTS", "REWARDS", "BalanceEnv", "BalanceVectorEnv", "EnvOptionError",
           "FurutaEnv", "FurutaVectorEnv", "SwingUpEnv", "SwingUpHardwareEnv",
           "SwingUpVectorEnv", "register"]
