"""The environment as a learned controller sees it: its observation, at its rate, in the loop.

:class:`HistoryVectorEnv` wraps groups of vector-environment lanes (:mod:`furuta.envs.vector`)
that run at a *loop* rate (500 Hz or 1 kHz, the robustness study's and the QUBE's) and lets a
policy act at its own, lower *control* rate (100 Hz by default): the policy's action is held for
``loop_rate / rate`` samples, as :class:`furuta.studies.robustness.policy.HeldPolicy` holds it
in the study, so the sensor chain (encoders, velocity filters at the loop rate) is the study's.
Each group has its own options (the uncertainty set, the loop rate, ...): a batch of 8 lanes
can mix the measured set and the QUBE-Servo 2 population at both loop rates.

The observation is :func:`furuta.control.policy.observe` of the loop's measurements (the
function :class:`furuta.control.policy.PolicyController` calls at run time) with
:class:`~furuta.control.policy.History` keeping the frames, so a policy trained here sees the
numbers it will see when it runs.

``balance="lqr"`` trains the swing-up of a hybrid: once the measured pendulum is within
``catch`` (0.2 rad) of upright, the lane's voltage is the LQR's ``-K [theta, wrap(alpha - pi),
theta', alpha']`` at every loop sample for the rest of the episode (the supervisor's default
``release = 0``), as the supervisor's ``policy+lqr`` runs it; the policy's own actions are what
its history records.

Rewards are the mean of the loop samples' rewards over a control period (so a return is on
the scale of a 100 Hz environment's).  Autoreset is ``SAME_STEP``: a lane that ends (arm limit,
divergence, time limit) at any loop sample is reset at the end of the step; ``info["final_obs"]``
(``(n, obs)``, rows of the lanes that ended, with mask ``info["_final_obs"]``) holds the
observation of its last measurement and ``info["metrics"]`` its episode's metrics.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from furuta.constants import CATCH
from furuta.control.policy import LAYOUTS, VEL_CLIP, History, observe, wrap
from furuta.envs.config import EnvOptionError
from furuta.envs.vector import BalanceVectorEnv, SwingUpVectorEnv

_TASKS = {"furuta/SwingUp-v0": SwingUpVectorEnv, "furuta/Balance-v0": BalanceVectorEnv}


class HistoryVectorEnv(VectorEnv):
    """Lanes in ``groups`` (a list of ``(num_envs, options)``, each options dict those of the
    environment, its ``rate`` the loop rate, a whole multiple of ``rate``), acted on at
    ``rate`` [Hz] with observation ``layout`` (module docstring)."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, groups, *, rate: float = 100.0, layout: str = "history-v1",
                 balance: str = "none", lqr_gain=None, catch: float = CATCH,
                 env_id: str = "furuta/SwingUp-v0"):
        if layout not in LAYOUTS:
            raise EnvOptionError(f"option layout: unknown {layout!r}; choose from "
                                 f"{', '.join(LAYOUTS)}")
        if balance not in ("none", "lqr"):
            raise EnvOptionError(f"option balance must be 'none' or 'lqr', got {balance!r}")
        if balance == "lqr" and (lqr_gain is None or len(lqr_gain) != 4):
            raise EnvOptionError("option lqr_gain: balance='lqr' needs the 4 gains K")
        if env_id not in _TASKS:
            raise EnvOptionError(f"option env_id: one of {', '.join(_TASKS)}")
        self.rate, self.layout, self.balance, self.catch = float(rate), layout, balance, catch
        self.K = None if lqr_gain is None else np.asarray(lqr_gain, dtype=np.float64)
        self.groups = []
        for n, options in groups:
            base = _TASKS[env_id](int(n), autoreset_mode=AutoresetMode.DISABLED, **options)
            ratio = base.config.rate / self.rate
            hold = round(ratio)
            if hold < 1 or not math.isclose(ratio, hold, rel_tol=1e-9):
                raise EnvOptionError(f"loop rate {base.config.rate:g} Hz is not a whole "
                                     f"multiple of the control rate {self.rate:g} Hz")
            self.groups.append(_Group(base, hold, History(layout, (int(n),))))
        self.num_envs = sum(g.n for g in self.groups)
        first = self.groups[0].base.config
        self.v_max = first.v_max
        self.obs_high = first.observation_high().astype(np.float64)
        size = LAYOUTS[layout][0]
        if layout == "history-v1":
            high = np.ones(size, dtype=np.float32)
            high[4:8] = VEL_CLIP
        else:
            high = self.obs_high.astype(np.float32)
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.measurements = np.zeros((self.num_envs, 4))

    def _obs(self, g: _Group, y: np.ndarray) -> np.ndarray:
        h = g.history
        return observe(self.layout, h.angles, h.actions, self.rate, y, self.obs_high)

    def reset(self, *, seed=None, options=None):
        obs, j = [], 0
        for g in self.groups:
            g.base.reset(seed=None if seed is None else int(seed) + j, options=options)
            y = g.base.measurements
            g.history.start(y)
            g.caught[:] = False
            self.measurements[j:j + g.n] = y
            obs.append(self._obs(g, y))
            j += g.n
        return np.concatenate(obs), {}

    def step(self, actions):
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(self.num_envs), -1.0, 1.0)
        n = self.num_envs
        obs = np.empty((n, LAYOUTS[self.layout][0]), dtype=np.float32)
        final = np.zeros_like(obs)
        rew = np.zeros(n)
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        metrics = np.empty(n, dtype=object)
        j = 0
        for g in self.groups:
            s = slice(j, j + g.n)
            r, te, tr, done, y_end, met = self._hold(g, a[s])
            g.history.act(a[s])
            y = g.base.measurements
            y[done] = y_end[done]
            g.history.push(y)  # the ended lanes' last frames: their final observation
            final[s][done] = self._obs(g, y)[done]
            if done.any():
                g.base.reset(options={"reset_mask": done})
                y = g.base.measurements
                g.history.start(y, done)
                g.caught[done] = False
            self.measurements[s] = y
            obs[s] = self._obs(g, y)
            rew[s], term[s], trunc[s] = r, te, tr
            metrics[s] = met
            j += g.n
        ended = term | trunc
        info = {"final_obs": final, "_final_obs": ended, "metrics": metrics, "_metrics": ended}
        return obs, rew, term, trunc, info

    def _hold(self, g: _Group, a: np.ndarray):
        """``g.hold`` loop samples of group ``g`` with action ``a`` (or the LQR's); returns the
        mean rewards, the ends, each ended lane's last measurement and metrics."""
        base, n = g.base, g.n
        rew = np.zeros(n)
        term = np.zeros(n, dtype=bool)
        trunc = np.zeros(n, dtype=bool)
        done = np.zeros(n, dtype=bool)
        y_end = np.zeros((n, 4))
        met = np.empty(n, dtype=object)
        for k in range(g.hold):
            u = a
            if self.balance == "lqr":
                y = base.measurements
                g.caught |= np.abs(wrap(y[:, 1] - np.pi)) < self.catch
                if g.caught.any():
                    up = y.copy()
                    up[:, 1] = wrap(y[:, 1] - np.pi)
                    u = np.where(g.caught, -(up @ self.K) / self.v_max, a)
            u = np.where(done, 0.0, u)
            _, r, te, tr, info = base.step(u.reshape(n, 1))
            live = ~done
            rew += np.where(live, r, 0.0)
            ends = te | tr
            new = ends & live
            if new.any():
                y_end[new] = base.measurements[new]
                term |= te & new
                trunc |= tr & new
                for i in np.flatnonzero(new):
                    met[i] = info["metrics"][i]
                done |= new
            if ends.any() and k + 1 < g.hold:  # DISABLED autoreset: reset to step on
                base.reset(options={"reset_mask": ends})
        return rew / g.hold, term, trunc, done, y_end, met


class _Group:
    """One vector environment of lanes and what the wrapper keeps for them."""

    def __init__(self, base, hold: int, history: History):
        self.base, self.hold, self.history = base, hold, history
        self.n = base.num_envs
        self.caught = np.zeros(self.n, dtype=bool)
