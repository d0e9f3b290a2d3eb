r"""``furuta/SwingUpHardware-v0``: a policy on the real QUBE, or the virtual one, through the
real-time loop of ``furuta run``.

The loop (:class:`furuta.hardware.loop.Session`) owns the QUBE for an episode and keeps every
safety of ``furuta run``: 0 V, encoders zeroed and amplifier on at the start, the rest check
(the pendulum must hang still), the arm limit, the pendulum over-speed, the amplifier-fault and
stall inputs, a late sample, every catchable signal that would end the process (the session's
signal policy, :mod:`furuta.hardware.safety`), the watchdog or the software deadman, and the
one safe stop on every way out.  The loop runs in a thread of its own, and its policy is the
agent: at each sample it hands the measured angles to :meth:`~SwingUpHardwareEnv.step` and
waits for the next action.  The observation, reward and episode end come from the compiled
kernel of the simulated environments in its ``MEASURE`` mode, with the host part of the sensor
chain (:func:`furuta.hardware.virtual.host_sensors`: the velocity filter of the fidelity), so a
policy trained with ``fidelity="realistic"`` sees what it saw in training.

The virtual QUBE (``hardware="virtual"``, the default) is the simulator behind the same
counts-in / volts-out interface, paced by ``clock``: the wall clock by default, or a
:class:`~furuta.hardware.clock.FakeClock` with which a test does not wait (and does not depend
on how precisely the machine keeps time).  A real QUBE is paced by its card.

Real time is the agent's problem: the loop waits for each action for at most the stall limit
(0.1 s, then the run stops as ``hil_error``), so train elsewhere and evaluate here, or update
the policy between episodes.
"""

from __future__ import annotations

import math
import queue
import threading

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from furuta.constants import ARM_LIMIT
from furuta.control.supervisor import MODE_BALANCE, MODE_SWING
from furuta.envs.config import EnvOptionError, make_config
from furuta.envs.core import RENDER_MODES
from furuta.envs.kernel import IO_ACT, IO_AD, IO_AL, IO_MODE, IO_T, IO_TD, IO_TH, MEASURE, RESET
from furuta.envs.lanes import Lanes
from furuta.envs.render import Window, frame
from furuta.hardware import HARDWARE, HardwareError, Limits, QubeHIL, Session, VirtualQube
from furuta.hardware.hil import AMPLIFIER_LIMIT
from furuta.hardware.loop import OVERSPEED, amplifier_problem, rate_problem
from furuta.hardware.virtual import host_sensors
from furuta.sim.fidelity import FIDELITY

#: seconds to wait for the loop's next sample before giving up on it (a stuck driver)
SAMPLE_TIMEOUT = 10.0


class _AgentPolicy:
    """The loop's policy: hand each sample to the environment, wait for its voltage."""

    balance_only = False

    def __init__(self, n: int, rate: float, catch: float, sensors, v_max: float):
        self.n = n
        self.T = 1.0 / rate
        self.catch = catch
        self.sensors = sensors
        self.v_max = v_max
        self.samples: queue.Queue = queue.Queue()
        self.volts: queue.Queue = queue.Queue()

    def next_t(self, k: int) -> float:
        return k * self.T

    def __call__(self, k: int, theta: float, alpha: float):
        self.samples.put(("sample", k, theta, alpha))
        t = k * self.T
        up = abs(math.remainder(alpha - math.pi, 2.0 * math.pi)) < self.catch
        mode = MODE_BALANCE if up else MODE_SWING
        if k >= self.n:
            return t, 0.0, mode  # the final sample holds nothing
        return t, self.volts.get(), mode


class SwingUpHardwareEnv(gym.Env):
    r"""Swing up and balance the pendulum of a real QUBE-Servo 2/3, or the virtual one.

    ## Description

    The task of ``furuta/SwingUp-v0`` on a QUBE through the real-time loop of ``furuta run``
    (module docstring, docs/hardware.md): each ``step`` writes the action's voltage, the loop
    holds it until the next sample of the card's clock and reads the encoders.

    ## Action Space

    ``Box(-1, 1, (1,), float32)``, scaled to ``±v_max`` (default 10 V) and clamped by the loop.

    ## Observation Space

    As ``furuta/SwingUp-v0``: ``[cos θ, sin θ, cos α, sin α, θ̇, α̇]`` (float32), the angles from
    the encoders (2048 counts), the velocities from the fidelity's velocity filter.

    ## Rewards

    As ``furuta/SwingUp-v0`` (``reward`` option), from the measured state.

    ## Starting State

    Hanging at rest: every episode opens the QUBE, zeroes the encoders with the pendulum hanging
    and, unless ``require_rest=False``, checks for 0.25 s that it is still (a swing-up from a
    moving pendulum is refused).  The virtual QUBE starts from rest, or from
    ``reset(options={"state": [...]})``.

    ## Episode End

    ``terminated`` when the loop stops for safety (arm limit, over-speed, amplifier fault,
    stall, late sample, Ctrl-C, a HIL error); ``truncated`` after ``t_final`` seconds.
    ``info["stop_reason"]``, ``info["stop_detail"]``, ``info["metrics"]`` and ``info["log"]``
    (the :class:`~furuta.hardware.log.RunLog`, as ``furuta run --output`` writes it) come with
    the last step.

    ## Arguments

    ``hardware`` (``"virtual"``, ``"qube-servo-2"``, ``"qube-servo-3"``), ``board_id``,
    ``clock`` (paces the virtual QUBE; default the wall clock), ``signs`` (encoder signs of a
    ``furuta hw check`` profile), ``overspeed`` [rad/s], ``require_rest``, and the options of
    ``furuta/SwingUp-v0``: ``plant``, ``preset``, ``fidelity`` (default ``"realistic"``: the
    virtual QUBE's plant and, on any QUBE, the velocity filter), ``rate`` (default 100 Hz),
    ``v_max``, ``t_final``, ``arm_limit`` (must be > 0 on a real QUBE), ``reward``,
    ``render_mode``; ``amplifier_limit`` [V] (a real QUBE only: ``v_max`` may not exceed it;
    default 10 V, the QUBE-Servo 2 and 3 limit of ``furuta run``).  A ``rate`` the loop, the
    watchdog or the encoders cannot serve is refused (docs/hardware.md, the rate limits), and
    the loop's signal policy is ``furuta run``'s: every catchable signal that would end the
    process ends the episode in the QUBE's safe stop (the episode's last step reports it,
    ``stop_reason`` ``"interrupted"``), and the next ``reset`` raises ``KeyboardInterrupt``
    instead of starting another episode, as ``furuta run`` ends after a signal.

    ## Version History

    * v0: initial version.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 50}

    def __init__(self, *, hardware: str = "virtual", board_id: str = "0", clock=None,
                 signs=(1, 1), overspeed: float | None = None, require_rest: bool = True,
                 plant: str = "paper", preset="qube-servo-2", fidelity: str = "realistic",
                 rate: float = 100.0, v_max: float | None = None, t_final: float = 10.0,
                 arm_limit: float = ARM_LIMIT, reward: str = "height",
                 render_mode: str | None = None, amplifier_limit: float | None = None,
                 **unknown):
        if unknown:
            raise EnvOptionError(f"unknown option {sorted(unknown)[0]!r} of the hardware "
                                 "environment")
        if hardware not in HARDWARE:
            raise EnvOptionError(f"option hardware: unknown QUBE {hardware!r}; choose from "
                                 f"{', '.join(HARDWARE)}")
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise EnvOptionError(f"option render_mode: unknown mode {render_mode!r}")
        if fidelity not in FIDELITY:
            raise EnvOptionError(f"option fidelity: unknown fidelity {fidelity!r}; choose from "
                                 f"{', '.join(FIDELITY)}")
        if hardware != "virtual" and not arm_limit > 0:
            raise EnvOptionError("option arm_limit: the arm limit cannot be switched off on a "
                                 "real QUBE")
        self.device_sensors = FIDELITY[fidelity].sensors
        self.config = make_config(plant=plant, preset=preset, fidelity=fidelity, rate=rate,
                                  v_max=v_max, t_final=t_final, arm_limit=arm_limit,
                                  reward=reward, sensors=host_sensors(self.device_sensors))
        try:
            self.limits = Limits(v_max=self.config.v_max, arm_limit=self.config.arm_limit,
                                 overspeed=OVERSPEED if overspeed is None else overspeed)
        except ValueError as exc:
            raise EnvOptionError(f"option overspeed: {exc}") from None
        problem = rate_problem(self.config.rate, self.limits.overspeed)
        if problem is not None:  # what the loop, the watchdog and the encoders can serve
            raise EnvOptionError(f"option rate: {problem}")
        if hardware == "virtual":
            if amplifier_limit is not None:
                raise EnvOptionError("option amplifier_limit: the virtual QUBE's amplifier is "
                                     "the model's (v_max); the option is for a real QUBE")
        else:
            amp = AMPLIFIER_LIMIT[hardware] if amplifier_limit is None else amplifier_limit
            if not (isinstance(amp, int | float) and math.isfinite(amp) and amp > 0):
                raise EnvOptionError(f"option amplifier_limit: a positive number of volts, got "
                                     f"{amplifier_limit!r}")
            too_high = amplifier_problem(self.config.v_max, amp, f"the {hardware}'s")
            if too_high is not None:
                raise EnvOptionError(f"option v_max: {too_high} (state a higher rating with "
                                     "amplifier_limit)")
            amplifier_limit = float(amp)
        self.amplifier_limit = amplifier_limit
        if tuple(signs) not in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            raise EnvOptionError(f"option signs must be two of +1/-1, got {signs!r}")
        self.hardware, self.board_id, self.clock = hardware, str(board_id), clock
        self.signs = (int(signs[0]), int(signs[1]))
        self.require_rest = bool(require_rest)
        self.render_mode = render_mode
        high = self.config.observation_high()
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self._lanes = Lanes(self.config, 1)
        self._session: Session | None = None
        self._policy: _AgentPolicy | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self._window: Window | None = None
        self.qube = None
        self.log = None
        self._signalled: str | None = None  # the signal that stopped the last episode

    # -- one episode -------------------------------------------------------------------------
    def _open(self, x0):
        if self.hardware == "virtual":
            seed = int(self.np_random.integers(0, 2**31))
            return VirtualQube(self.config.params, self.config.plant,
                               sensors=self.device_sensors, x0=x0, seed=seed,
                               substeps=self.config.substeps, clock=self.clock)
        return QubeHIL(self.hardware, self.board_id, clock=self.clock,
                       amplifier_limit=self.amplifier_limit)

    def _loop(self, session: Session, policy: _AgentPolicy) -> None:
        try:
            log = session.run(policy, policy.n, info={"hardware": self.hardware,
                                                     "environment": "furuta/SwingUpHardware-v0"})
            policy.samples.put(("end", log))
        except BaseException as exc:  # the loop has stopped the QUBE; hand the error over
            policy.samples.put(("error", exc))

    def _next(self):
        try:
            return self._policy.samples.get(timeout=SAMPLE_TIMEOUT)
        except queue.Empty:
            self._stop("no sample from the loop")
            raise HardwareError(f"the real-time loop gave no sample for {SAMPLE_TIMEOUT:g} s"
                                ) from None

    def _stop(self, why: str):
        """End a running episode: ask the loop to stop at its next sample, release it, wait;
        returns the loop's last message (``("end", log)``) if it sent one."""
        session, policy, thread = self._session, self._policy, self._thread
        if session is None:
            return None
        if thread is not None and thread.is_alive() and policy is not None:
            session.guard.ask(why)
            policy.volts.put(0.0)
            thread.join(timeout=SAMPLE_TIMEOUT)
        self._close_session(session)
        self._running = False
        last = None
        while policy is not None and not policy.samples.empty():
            last = policy.samples.get_nowait()
        return last

    def _close_session(self, session: Session) -> None:
        """Safe stop, former signal handlers; remember a signal that stopped the episode."""
        session.__exit__(None, None, None)
        if session.guard.count:
            self._signalled = session.guard.name
        self._session = self._thread = None

    def _observe(self, theta: float, alpha: float, mode: int, action: float = 0.0):
        lanes = self._lanes
        io = lanes.io
        io[IO_TH, 0], io[IO_AL, 0], io[IO_TD, 0], io[IO_AD, 0] = theta, alpha, np.nan, np.nan
        io[IO_MODE, 0], io[IO_ACT, 0] = mode, action
        lanes.run()

    # -- the Gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._stop("the environment's reset")
        if self._signalled is not None:  # a signal asks the process to stop: do not go on
            name, self._signalled = self._signalled, None
            raise KeyboardInterrupt(f"{name} stopped the last episode; the QUBE is stopped")
        options = dict(options or {})
        state = options.pop("state", None)
        if options:
            raise EnvOptionError(f"unknown reset option {sorted(options)[0]!r}")
        if state is not None and self.hardware != "virtual":
            raise EnvOptionError("reset option state: only the virtual QUBE can start anywhere")
        x0 = (0.0, 0.0, 0.0, 0.0) if state is None else tuple(float(v) for v in state)
        qube = self._open(x0)
        session = Session(qube, self.config.rate, limits=self.limits, signs=self.signs)
        session.__enter__()
        self.qube, self._session, self._policy, self.log = qube, session, None, None
        try:
            session.start()
            if self.require_rest:
                rest = session.rest()
                if not rest.at_rest:
                    raise HardwareError(f"the pendulum is not hanging at rest "
                                        f"({rest.describe()}): let it settle and reset again")
        except BaseException:
            self._stop("a failed start")
            raise
        self._policy = _AgentPolicy(self.config.n_steps, self.config.rate, self._lanes.catch,
                                    self.config.sensors, self.config.v_max)
        self._thread = threading.Thread(target=self._loop, args=(session, self._policy),
                                        name="furuta-env-loop", daemon=True)
        self._thread.start()
        self._running = True
        msg = self._next()
        if msg[0] != "sample":
            info = self._finish(msg)
            raise HardwareError(f"the run stopped at its first sample: {info['stop_reason']} "
                                f"({info['stop_detail']})")
        self._observe(msg[2], msg[3], RESET)
        if self.render_mode == "human":
            self.render()
        return self._lanes.observation(0), self._lanes.info(0, False)

    def step(self, action):
        if not self._running:
            raise gym.error.ResetNeeded("the episode has ended: call reset()")
        a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {action!r}")
        a = min(max(a, -1.0), 1.0)
        self._policy.volts.put(a * self.config.v_max)
        msg = self._next()
        lanes = self._lanes
        if msg[0] == "sample":
            self._observe(msg[2], msg[3], MEASURE, a)
            terminated, truncated = bool(lanes.terminated()[0]), bool(lanes.truncated()[0])
            info = lanes.info(0, False)
            if truncated:  # the final sample: the loop ends by itself
                info.update(self._finish(self._next()))
            elif terminated:  # the environment's own end: stop the loop at its next sample
                last = self._stop("the environment's end of the episode")
                if last is not None:
                    info.update(self._finish(last, joined=True))
        else:  # the loop stopped for safety before asking for a voltage
            info = self._finish(msg)
            log = self.log
            if log.samples:
                self._observe(log.cols["theta"][-1], log.cols["alpha"][-1], MEASURE, a)
            info = {**lanes.info(0, False), **info}
            terminated = info["stop_reason"] != "t_final"
            truncated = not terminated
        if self.render_mode == "human":
            self.render()
        return lanes.observation(0), float(lanes.rewards()[0]), terminated, truncated, info

    def _finish(self, msg, joined: bool = False) -> dict:
        """The loop has ended: join it, close the session; the end of the episode's info."""
        if not joined:
            if self._thread is not None:
                self._thread.join(timeout=SAMPLE_TIMEOUT)
            self._close_session(self._session)
            self._running = False
        if msg[0] == "error":
            raise msg[1]
        self.log = log = msg[1]
        return {"stop_reason": log.stop_reason, "stop_detail": log.stop_detail,
                "metrics": log.metrics, "log": log}

    @property
    def measurement(self) -> np.ndarray:
        """The last sample: encoder angles and the filter's velocities."""
        return self._lanes.measurement(0)

    @property
    def time(self) -> float:
        """The time of the last sample [s] (0 at the reset)."""
        return float(self._lanes.io[IO_T, 0])

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode")
            return None
        th, al = self.measurement[:2]
        p = self.config.params
        img = frame(th, al, float(self._lanes.info(0, False)["voltage"]), self.config.v_max,
                    p.Lr, p.Lp)
        if self.render_mode == "rgb_array":
            return img
        if self._window is None:
            self._window = Window(type(self).__name__)
        self._window.show(img, 1.0 / self.metadata["render_fps"])
        return None

    def close(self):
        self._stop("the environment's close")
        if self._window is not None:
            self._window.close()
            self._window = None
