"""The single environments: ``furuta/SwingUp-v0`` and ``furuta/Balance-v0``.

Each is one lane of the compiled kernel (:mod:`furuta.envs.kernel`), the same lane the vector
environment runs ``num_envs`` of (:mod:`furuta.envs.vector`).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from furuta.envs.config import EnvConfig, EnvOptionError, check_states, make_config
from furuta.envs.kernel import IO_ACT, IO_MODE, IO_REW, IO_T, IO_TERM, IO_TRUNC, STEP, env_lanes
from furuta.envs.lanes import Lanes
from furuta.envs.render import Window, frame
from furuta.plant.params import Params

#: the options every environment takes (besides ``render_mode``), in the order of the docs
OPTIONS = ("plant", "preset", "fidelity", "sensors", "rate", "v_max", "t_final", "arm_limit",
           "fall_limit", "reward", "randomize", "init")
RENDER_MODES = ("rgb_array", "human")


def task_options(task: dict, given: dict, unknown: dict, render_mode) -> dict:
    """The options of a task: its defaults, then the given ones; unknown names are refused."""
    if unknown:
        name = sorted(unknown)[0]
        raise EnvOptionError(f"unknown option {name!r}; the options are: "
                             f"{', '.join(OPTIONS)}, render_mode")
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise EnvOptionError(f"option render_mode: unknown mode {render_mode!r}; choose from "
                             f"{', '.join(RENDER_MODES)} or None")
    return {**task, **{k: v for k, v in given.items() if v is not None}}


class FurutaEnv(gym.Env):
    r"""The Quanser QUBE-Servo rotary (Furuta) pendulum, simulated with the project's model.

    ## Description

    A DC motor turns a horizontal arm (angle θ) at whose end a pendulum swings freely (angle α,
    0 hanging down, π upright).  ``furuta/SwingUp-v0`` starts hanging: swing the pendulum up
    and balance it.  ``furuta/Balance-v0`` starts near upright: keep it there.  The plant is
    eq. (1) of Rodríguez-Cortés (Kybernetika 2018) with the QUBE-Servo 2 parameters, or the
    rigid-body model, integrated by the simulator's own functions (classical RK4 at the
    project's 1 ms step, :func:`furuta.sim.loop.integrate`), through the simulator's sensor
    chain (encoders, velocity filters, noise, delay; :mod:`furuta.sim.sensors`) at the chosen
    fidelity.  Each step holds the action's voltage for one control period (default 100 Hz:
    ten RK4 steps).

    ## Action Space

    ``Box(-1, 1, (1,), float32)``: the motor voltage as a fraction of ``v_max`` (default 10 V);
    values outside ``[-1, 1]`` saturate at ``±v_max`` (the amplifier).  A non-finite action is
    refused (``ValueError``).  Positive volts turn the arm towards positive θ.

    ## Observation Space

    ``Box(-high, high, (6,), float32)`` with ``high = [1, 1, 1, 1, θ̇_max, α̇_max]``:

    | index | observation | bound |
    |---|---|---|
    | 0, 1 | cos θ, sin θ | 1 |
    | 2, 3 | cos α, sin α (α = π upright) | 1 |
    | 4 | θ̇ [rad/s] | ``ceil(1.25 v_max / km)``, 298 rad/s at 10 V |
    | 5 | α̇ [rad/s] | 100 rad/s (twice the hardware loop's over-speed stop) |

    Angles and velocities are what the sensors measure: the true state with ``fidelity="ideal"``,
    the 2048-count encoder angles and Quanser's velocity filter with ``"realistic"``.  The
    velocities are clipped to their bounds.

    ## Rewards

    ``reward="height"`` (default), in ``[0, 1]`` per step::

        r = 0.8 (1 - cos α)/2 + 0.1 (1 - min((θ/θ_lim)², 1)) + 0.1 (1 - (V/v_max)²)

    (``θ_lim`` the arm limit).  Every term is at least 0, so ending an episode early never pays.
    ``"exp-quadratic"`` (SimuRLacra's) and ``"gym-brt"`` are also available; docs/envs.md
    compares them.

    ## Starting State

    Uniform in a box: ``init="hanging"`` (SwingUp) θ, α, θ̇, α̇ each in ±0.05; ``"upright"``
    (Balance) α in π ± 0.1, the others ±0.05; ``"uniform"`` α anywhere; or ``(low, high)``.
    ``reset(options={"state": [θ, α, θ̇, α̇]})`` starts from that exact state.  With
    ``randomize=True`` (or ``"v1"``) each reset also draws the plant from the robustness study's
    uncertainty set (±10 % masses, lengths and motor constants, log-uniform friction and
    damping, a cable spring; docs/robustness.md), with ``randomize="measured"`` from the set
    grounded in a QUBE-Servo 3's records (docs/uncertainty.md), both around ``preset``, from
    the generator that ``reset(seed=...)`` seeds.

    ## Episode End

    * ``terminated``: the arm leaves ``|θ| <= arm_limit`` (default 135°, the QUBE's cable limit),
      the state diverges, or (Balance, ``fall_limit``) the pendulum falls further than
      ``fall_limit`` from upright (default 0.5 rad);
    * ``truncated``: ``t_final`` seconds (SwingUp 10 s, Balance 5 s: 1000 and 500 steps).

    ## Info

    ``t`` [s], ``voltage`` applied [V], ``energy`` of the pendulum [J] (``Mp Lp g`` = 0.0304 J
    upright at rest), ``mode`` (``"balance"`` within 0.2 rad of upright, else ``"swing"``),
    ``caught_at`` (first time within 0.2 rad of upright, or None), ``step``; at the episode's
    end ``metrics``, the metrics of ``furuta simulate`` (``balanced``: within 0.05 rad of upright
    for the whole last second, ``max_abs_theta``, ``rms_voltage``, ``swings``, ...).

    ## Arguments

    ``plant`` (``"paper"``: eq. 1, or ``"rigid"``), ``preset`` (a ``furuta presets`` name, a
    preset file ``file:PATH``, a :class:`furuta.Params` or a dict of parameter values), ``fidelity``
    (``"ideal"``, ``"realistic"``, ``"qube-python"``), ``sensors`` (a :class:`furuta.Sensors`
    replacing the fidelity's chain), ``rate`` [Hz] (control rate, default 100), ``v_max`` [V],
    ``t_final`` [s], ``arm_limit`` [rad] (0: off), ``fall_limit`` [rad] (0: off), ``reward``,
    ``randomize`` (False, True, ``"v1"``, ``"measured"``), ``init``, ``render_mode``
    (``"rgb_array"``, ``"human"``)::

        import gymnasium as gym
        import furuta.envs  # registers the environments
        env = gym.make("furuta/SwingUp-v0", fidelity="realistic", randomize=True)
        envs = gym.make_vec("furuta/SwingUp-v0", num_envs=1024)  # compiled lanes

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}
    #: the task's own defaults
    TASK: dict = {"t_final": 10.0, "init": "hanging", "fall_limit": 0.0}

    def __init__(self, *, plant: str | None = None, preset=None, fidelity: str | None = None,
                 sensors=None, rate: float | None = None, v_max: float | None = None,
                 t_final: float | None = None, arm_limit: float | None = None,
                 fall_limit: float | None = None, reward: str | None = None,
                 randomize: bool | str | None = None, init=None,
                 render_mode: str | None = None,
                 **unknown):
        given = dict(plant=plant, preset=preset, fidelity=fidelity, sensors=sensors, rate=rate,
                     v_max=v_max, t_final=t_final, arm_limit=arm_limit, fall_limit=fall_limit,
                     reward=reward, randomize=randomize, init=init)
        self.config: EnvConfig = make_config(**task_options(self.TASK, given, unknown,
                                                            render_mode))
        self.render_mode = render_mode
        high = self.config.observation_high()
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self._lanes = Lanes(self.config, 1)
        lanes = self._lanes
        # what a step reads and passes, once: the kernel's arrays, the lane's column of the
        # exchange (contiguous for one lane) and its observation
        self._args = lanes.args
        self._col = lanes.io[:, 0]
        self._obs = lanes.obs[0]
        self._generators = [None]
        self._window: Window | None = None
        self._render_every = max(1, round(self.config.rate / self.metadata["render_fps"]))
        self._ready = False

    # -- the Gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        state = options.pop("state", None)
        if options:
            raise EnvOptionError(f"unknown reset option {sorted(options)[0]!r}; the reset "
                                 "options are: state")
        lanes = self._lanes
        self._generators[0] = self.np_random
        lanes.prepare_resets([0], self._generators, None if state is None else
                             check_states(state))
        lanes.run()
        lanes.io[IO_MODE, 0] = STEP
        self._ready = True
        if self.render_mode == "human":
            self._show(force=True)
        return lanes.observation(0), lanes.info(0, False)

    def step(self, action):
        if not self._ready:
            raise gym.error.ResetNeeded("call reset() before step()")
        if type(action) is np.ndarray and action.shape == (1,):
            a = action.item()
        else:
            a = np.asarray(action, dtype=np.float64)
            if a.size != 1:
                raise ValueError(f"action must be one number in [-1, 1] (shape (1,)), got "
                                 f"{action!r}")
            a = a.item()
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {action!r}")
        col = self._col
        col[IO_ACT] = a
        env_lanes(*self._args)
        out = col.tolist()
        terminated = out[IO_TERM] != 0.0
        truncated = out[IO_TRUNC] != 0.0
        if self.render_mode == "human":
            self._show(force=terminated or truncated)
        return (self._obs.copy(), out[IO_REW], terminated, truncated,
                self._lanes.info(0, terminated or truncated, out))

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; give render_mode="
                            "'rgb_array' or 'human' to the environment")
            return None
        img = self._frame()
        if self.render_mode == "rgb_array":
            return img
        self._window_show(img)
        return None

    def close(self):
        if self._window is not None:
            self._window.close()
            self._window = None

    # -- the state, for tests and tools ----------------------------------------------------------
    @property
    def state(self) -> np.ndarray:
        """The true state ``[theta, alpha, theta', alpha']`` now."""
        return self._lanes.state(0)

    @property
    def measurement(self) -> np.ndarray:
        """What the sensors measured at the last sample (the observation before cos/sin)."""
        return self._lanes.measurement(0)

    @property
    def time(self) -> float:
        """The time of the last sample [s] (0 at the reset; jittered when the sensors are)."""
        return float(self._col[IO_T])

    @property
    def params(self) -> Params:
        """The plant of this episode (drawn at reset when ``randomize``)."""
        return self._lanes.params[0]

    def metrics(self) -> dict:
        """The metrics of the episode so far (``furuta simulate``'s keys)."""
        return self._lanes.metrics(0)

    # -- rendering -------------------------------------------------------------------------------
    def _frame(self) -> np.ndarray:
        th, al = self.state[:2]
        p = self.params
        return frame(th, al, float(self._lanes.info(0, False)["voltage"]), self.config.v_max,
                     p.Lr, p.Lp)

    def _show(self, force: bool = False) -> None:
        k = self._lanes.info(0, False)["step"]
        if force or k % self._render_every == 0:
            self._window_show(self._frame())

    def _window_show(self, img) -> None:
        if self._window is None:
            self._window = Window(type(self).__name__)
        self._window.show(img, self._render_every / self.config.rate)


class SwingUpEnv(FurutaEnv):
    __doc__ = FurutaEnv.__doc__
    TASK = {"t_final": 10.0, "init": "hanging", "fall_limit": 0.0}


class BalanceEnv(FurutaEnv):
    __doc__ = FurutaEnv.__doc__
    TASK = {"t_final": 5.0, "init": "upright", "fall_limit": 0.5}

