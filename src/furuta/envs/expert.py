"""A controller of the project as an environment's policy: :class:`Expert`.

For imitation learning (behaviour cloning, DAgger) and as a baseline beside a learned policy,
any controller that ``furuta simulate`` runs -- a law with its LQR, the planned ``traj+lqr``,
a Python controller -- acts in a single environment (``furuta/SwingUp-v0``, ``Balance-v0``, or
``furuta/SwingUpHardware-v0`` on a QUBE):
at each step it reads what the environment's sensors measured (:attr:`FurutaEnv.measurement`,
the same sensor chain, filters and noise as the policy sees) at the sample's time
(:attr:`FurutaEnv.time`), computes the supervisor's voltage with the compiled
:func:`~furuta.control.supervisor.control_step` (its mode, law state, table and latched stop
carried from step to step) and returns it as the action, ``volts / v_max``.  Fed its actions,
the environment runs the controller's closed loop of ``furuta simulate`` with the same
sensors and start (``tests/test_envs_expert.py``: the same voltages and states to round-off).

``traj+lqr`` is planned for the environment's rate and sensors before it acts: plan it with
``furuta.studies.optimal.tracking.traj_lqr_controller(params, rate=env_rate, sensors=...)``
and hand the controller over (this layer does not import the planner).
"""

from __future__ import annotations

import numpy as np

from furuta.control.external import Held, python_law_of
from furuta.control.feedback_linearization import controller_model
from furuta.control.registry import build_controller, planned
from furuta.control.supervisor import Supervisor, control_step, initial_cstate, law_decides
from furuta.plant.dynamics import plant_array


class Expert:
    """A controller acting in a single environment (module docstring).

    Parameters
    ----------
    env : gymnasium.Env
        A ``furuta`` environment (wrappers allowed: its ``unwrapped`` is used).
    controller : str or Supervisor, default "tecs+lqr"
        A registered name (designed on the environment's nominal plant, ``gains`` on top of
        the defaults), or a ready controller carrying its model (``traj+lqr`` planned for the
        environment's rate and sensors).
    **gains : float
        Gains by key for a named controller.

    Raises
    ------
    ValueError
        For a planned name (plan it first), or a controller without a model.

    Examples
    --------
    >>> import gymnasium as gym
    >>> import furuta.envs
    >>> from furuta.envs.expert import Expert
    >>> env = gym.make("furuta/SwingUp-v0", rate=500.0)
    >>> expert = Expert(env, "tecs-energy+lqr")
    >>> obs, info = env.reset(seed=0)
    >>> expert.reset()
    >>> action = expert(obs)
    >>> action.shape, bool(abs(action[0]) <= 1.0)
    ((1,), True)
    """

    def __init__(self, env, controller: str | Supervisor = "tecs+lqr", **gains):
        self.env = env.unwrapped
        cfg = self.env.config
        if isinstance(controller, str):
            if planned(controller):
                raise ValueError(f"{controller} is planned before the run: plan it for the "
                                 f"environment's {cfg.rate:g} Hz and sensors "
                                 "(furuta.studies.optimal.tracking.traj_lqr_controller) and "
                                 "give the controller")
            pm = controller_model(plant_array(cfg.preset_params, "paper"))
            controller = build_controller(controller, pm, **gains)
        if not isinstance(controller, Supervisor) or controller.model is None:
            raise ValueError("the expert needs a controller carrying its model "
                             "(furuta.build_controller gives one)")
        self.controller = controller
        self.v_max = cfg.v_max
        self._c = controller.pack()
        law = python_law_of(controller)
        # the whole chain the measurement passed (on a QUBE the encoders come before the host's)
        sensors = getattr(self.env, "device_sensors", cfg.sensors)
        self._held = None if law is None else Held(law.controller, cfg.rate, sensors)
        tab = controller.table(cfg.rate)
        self._tab = np.zeros(1) if self._held is not None else (tab if tab.size else None)
        self.reset()

    def reset(self) -> None:
        """Start again with the environment's episode: the controller's state at its start."""
        self._cs = np.array(initial_cstate(self._c))
        self.mode = 0  # the supervisor's mode at the last step (MODE_NAMES)
        if self._held is not None:
            self._held.reset()

    def __call__(self, obs=None) -> np.ndarray:
        """The action of this step from the environment's last measurement (``obs`` is not
        read: the expert sees the measurement behind it, velocities unclipped).

        Parameters
        ----------
        obs : array_like or None, default None
            The observation (ignored).

        Returns
        -------
        numpy.ndarray
            ``[volts / v_max]`` (``float64``: the environment scales it back to the volts).
        """
        t, y = self.env.time, np.array(self.env.measurement, dtype=float)
        if self._held is not None and law_decides(self._c, self._cs[0], self._cs[1], t, y):
            self._tab[0] = self._held(t, y.copy())
        v, self.mode = control_step(self._c, self._cs, t, y, self._tab)
        return np.array([v / self.v_max])
