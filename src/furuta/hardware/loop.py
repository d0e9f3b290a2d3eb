r"""The real-time loop: one sample at a time, counts in, volts out, and every way out safe.

A :class:`Session` owns a QUBE (:class:`~furuta.hardware.device.Qube`) for one run::

    with Session(qube, rate=500.0, limits=Limits(v_max=10.0)) as s:
        s.start()                     # 0 V, encoders zeroed, watchdog, amplifier on, sampling
        rest = s.rest()               # the pendulum must hang still (refuse a swing-up if not)
        log = s.run(ControllerPolicy(closed_loop), n_samples)

Per sample ``k`` :meth:`Session.run`:

1. blocks in ``qube.read()`` until the sample is taken (the card's hardware clock, or the
   virtual QUBE's clock) and time-stamps it;
2. reloads the watchdog / feeds the deadman (``qube.feed()``);
3. turns the counts into radians, ``angle = sign * counts * 2 pi / 2048`` (docs/hardware.md);
4. checks, in order: a stop asked by a signal (:mod:`furuta.hardware.safety`), the arm limit
   ``|theta| > arm_limit`` (latched: the run ends), the pendulum over-speed
   ``|alpha_k - alpha_{k-1}| > overspeed * T`` (counts of two hardware-timed samples, so exactly
   one period apart), the amplifier-fault and stall inputs (every ``fault_poll`` seconds: each
   poll is one more USB transaction), and a sample more than ``stall`` seconds late;
5. asks the policy for the voltage (:class:`ControllerPolicy`: ``ClosedLoop.step_angles``, the
   compiled per-sample function of ``simulate``), clamps it to ``+-v_max`` (a nan or infinite
   value stops the run) and writes it.

A session refuses a rate the loop, the watchdog or the encoders cannot serve
(:func:`rate_problem`) and a voltage limit above the QUBE's amplifier limit.  Whatever ends the
run -- its last sample, a safety stop, a signal, a HIL error, an exception --
``qube.safe_stop()`` runs in a ``finally`` (0 V, amplifier off, LED red, task stopped, card
closed, once).  Garbage collection is off inside the loop (a full collection of a
large heap takes up to 0.1 s here); :meth:`Session.start` collects once and freezes what
survives, before the amplifier is enabled, and the loop re-enables it when it ends.
"""

from __future__ import annotations

import contextlib
import gc
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from furuta.constants import ARM_LIMIT, CATCH, QUBE_AMPLIFIER_LIMIT
from furuta.control.gains import ControllerError
from furuta.control.supervisor import MODE_STOPPED, MODE_SWING
from furuta.hardware.device import FAULT_NAMES, RAD_PER_COUNT, HardwareError, HILFault, Qube
from furuta.hardware.log import MODE_EXCITE, MODE_WAIT, Recorder, RunLog
from furuta.hardware.priority import Priority, check_priority, realtime_priority
from furuta.hardware.safety import WATCHDOG_TIMEOUT, SignalGuard, holding_signals
from furuta.sim.sensors import QUBE, Sensors
from furuta.sim.stepper import ClosedLoop

#: pendulum speed [rad/s] that stops a run.  A pendulum falling from upright passes the bottom
#: at about 21 rad/s on the QUBE-Servo 2 (sqrt(2 Mp g Lp / (Jp + Mp Lp^2 / 4))), and the fastest
#: simulated swing-up of this package's controllers peaks at 32 rad/s (quanser+lqr, realistic
#: fidelity); 50 rad/s is only reached by a loop pumping energy with the wrong sign.
OVERSPEED = 50.0
#: a sample read more than this late [s] stops the run (the card's watchdog timeout as well)
STALL = 0.1
#: how often [s] the amplifier-fault and stall inputs are polled
FAULT_POLL = 0.01
#: the start: how long [s] the encoders are watched, and how many counts they may move
REST_TIME = 0.25
REST_COUNTS = 3
#: the documented start of a swing-up from rest (law (25) is zero at alpha = 0): 1 V for 50 ms,
#: the kick this package uses to compare controllers from rest (docs/controllers.md)
START_KICK = (1.0, 0.05)
#: a balance-only run hands over when |alpha - pi| < catch and holds 0 V again beyond this [rad]
BALANCE_RELEASE = 0.35
#: the loop's shortest sample period [s]: its own work per sample (read returned -> voltage
#: written) is 0.05-0.08 ms at the 99th percentile and its target 0.2 ms (docs/hardware.md,
#: Timing), so a shorter period leaves no time to wait for the next sample
MIN_PERIOD = 2e-4


@dataclass(frozen=True)
class Limits:
    """The safety limits of a run: ``v_max`` [V], ``arm_limit`` [rad] (0: off, virtual only),
    ``overspeed`` [rad/s], ``stall`` [s], ``fault_poll`` [s]."""

    v_max: float = QUBE_AMPLIFIER_LIMIT
    arm_limit: float = ARM_LIMIT
    overspeed: float = OVERSPEED
    stall: float = STALL
    fault_poll: float = FAULT_POLL

    def __post_init__(self):
        for name in ("v_max", "overspeed", "stall", "fault_poll"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v}")
        if not (math.isfinite(self.arm_limit) and self.arm_limit >= 0):
            raise ValueError(f"arm_limit must be >= 0 rad, got {self.arm_limit}")


def rate_problem(rate: float, overspeed: float = OVERSPEED,
                 watchdog_timeout: float = WATCHDOG_TIMEOUT) -> str | None:
    """Why the loop cannot run at ``rate`` [Hz], or ``None`` if it can.  With ``T = 1 / rate``:

    * the loop: ``T >= MIN_PERIOD``;
    * the watchdog: ``T <= watchdog_timeout / 2``, it is reloaded once a sample and half its
      timeout is left for a late sample (else a sample on time lets it expire);
    * the encoders: ``RAD_PER_COUNT / T <= overspeed``, one count between two samples must not
      read as an over-speed (2048 counts per revolution: ``rate <= overspeed * 2048 / 2 pi``).
    """
    if not (math.isfinite(rate) and rate > 0):
        return f"the sample rate must be a positive number of Hz, got {rate}"
    T = 1.0 / rate
    if T < MIN_PERIOD:
        return (f"a sample period of {T * 1e3:.3g} ms is shorter than the loop's shortest, "
                f"{MIN_PERIOD * 1e3:g} ms: at most {1.0 / MIN_PERIOD:g} Hz")
    if T > watchdog_timeout / 2.0:
        return (f"a sample period of {T:.3g} s is longer than half the "
                f"{watchdog_timeout:g} s watchdog timeout (the watchdog is reloaded once a "
                f"sample): at least {2.0 / watchdog_timeout:g} Hz")
    if RAD_PER_COUNT * rate > overspeed:
        return (f"at {rate:g} Hz one encoder count between two samples is "
                f"{RAD_PER_COUNT * rate:.3g} rad/s, above the over-speed limit of "
                f"{overspeed:g} rad/s: at most {overspeed / RAD_PER_COUNT:.0f} Hz, or a higher "
                "over-speed limit")
    return None


def amplifier_problem(v_max: float, limit: float, whose: str = "the") -> str | None:
    """Why a voltage limit of ``v_max`` [V] cannot be commanded through an amplifier rated
    ``limit`` [V] (``"24 V is above the qube-servo-2's amplifier limit of 10 V"``, with
    ``whose`` = ``"the qube-servo-2's"``), or ``None`` if it can: ``v_max <= limit``.  The one
    check of ``furuta run``, ``furuta hw excite``, the lab, the environment and
    :class:`Session`."""
    if v_max > limit:
        return f"{v_max:g} V is above {whose} amplifier limit of {limit:g} V"
    return None


def _wrap(a: float) -> float:
    return a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))


class ControllerPolicy:
    """A :class:`~furuta.sim.stepper.ClosedLoop` as the loop's policy.

    A balance-only controller (no swing-up law) holds 0 V (mode ``wait``) until the pendulum is
    brought within ``catch`` of upright by hand, and again whenever it leaves ``release``.
    """

    def __init__(self, closed_loop: ClosedLoop, *, release: float = BALANCE_RELEASE):
        self.cl = closed_loop
        ctrl = closed_loop.controller
        self.balance_only = ctrl.swing is None
        self.catch = float(ctrl.catch)
        self.release = max(float(release), self.catch)
        self.engaged = False
        self.sensors = closed_loop.sensors
        # load the compiled per-sample function now, not at the first sample
        closed_loop.warm_up()

    def next_t(self, k: int) -> float:
        return self.cl.t

    def __call__(self, k: int, theta: float, alpha: float):
        cl = self.cl
        t = cl.t
        v = cl.step_angles(t, theta, alpha)
        if self.balance_only:
            err = abs(_wrap(alpha - math.pi))
            if self.engaged:
                self.engaged = err <= self.release
            else:
                self.engaged = err < self.catch
            if not self.engaged:
                return t, 0.0, MODE_WAIT
        return t, v, cl.mode_code


class SignalPolicy:
    """An open-loop voltage ``signal(t)``, with an optional centring of the arm,
    ``V = signal(t) - center * theta`` [V/rad] (``hw excite``)."""

    balance_only = False
    catch = CATCH

    def __init__(self, signal: Callable[[float], float], rate: float, center: float = 0.0,
                 sensors: Sensors = QUBE):
        self.signal = signal
        self.T = 1.0 / rate
        self.center = float(center)
        self.sensors = sensors

    def next_t(self, k: int) -> float:
        return k * self.T

    def __call__(self, k: int, theta: float, alpha: float):
        t = k * self.T
        return t, self.signal(t) - self.center * theta, MODE_EXCITE


@dataclass(frozen=True)
class Rest:
    """The encoders watched at 0 V before a run: how far each moved [counts], where they ended."""

    arm_spread: int
    pend_spread: int
    arm: int
    pend: int

    @property
    def at_rest(self) -> bool:
        return (self.arm_spread <= REST_COUNTS and self.pend_spread <= REST_COUNTS
                and abs(self.pend) <= REST_COUNTS)

    def describe(self) -> str:
        return (f"in {REST_TIME:g} s at 0 V the pendulum moved {self.pend_spread} counts and the "
                f"arm {self.arm_spread} (at most {REST_COUNTS} each at rest)")


class Session:
    """One run on one QUBE (a context manager: the QUBE is safely stopped on the way out)."""

    def __init__(self, qube: Qube, rate: float, *, limits: Limits | None = None,
                 signs: tuple[int, int] = (1, 1), priority: int = 0):
        limits = limits or Limits()
        problem = rate_problem(rate, limits.overspeed, qube.watchdog_timeout)
        if problem is None and tuple(signs) not in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            problem = f"encoder signs must be +-1, got {signs}"
        if problem is None:
            too_high = amplifier_problem(limits.v_max, qube.v_limit)
            problem = None if too_high is None else f"a voltage limit of {too_high}"
        if problem is not None:  # refused: the QUBE, open already, is released
            qube.safe_stop()
            raise ValueError(problem)
        self.qube = qube
        self.rate = float(rate)
        self.limits = limits
        self.signs = (int(signs[0]), int(signs[1]))
        self.guard = SignalGuard()
        self.priority = check_priority(priority)
        #: what the real-time scheduling request obtained (set by :meth:`start`)
        self.scheduling: Priority | None = None
        self._undo = contextlib.ExitStack()
        self.started = False
        self._frozen = False

    def __enter__(self):
        self.guard.__enter__()
        return self

    def __exit__(self, *exc) -> None:
        try:
            self.qube.safe_stop()
        finally:
            self._undo.close()  # normal scheduling again, memory unlocked
            self.guard.__exit__(*exc)
            if self._frozen:
                gc.unfreeze()
                self._frozen = False

    def start(self) -> None:
        """0 V, encoders zeroed, watchdog, amplifier on, sampling at the rate (``qube.start``).

        A full garbage collection first (about 0.1 s with numba loaded: too long once the
        watchdog runs), then the surviving objects are frozen out of later collections.  With a
        ``priority`` the process then runs at SCHED_FIFO with locked memory until the session
        ends (:mod:`furuta.hardware.priority`)."""
        self.scheduling = self._undo.enter_context(realtime_priority(self.priority))
        gc.collect()
        gc.freeze()
        self._frozen = True
        self.qube.start(self.rate)
        self.started = True

    def rest(self, seconds: float = REST_TIME) -> Rest:
        """Read the encoders at 0 V for ``seconds``."""
        q = self.qube
        arm, pend = [], []
        for _ in range(max(2, round(seconds * self.rate))):
            a, p = q.read()
            q.feed()
            q.write(0.0)
            arm.append(a)
            pend.append(p)
        return Rest(max(arm) - min(arm), max(pend) - min(pend), arm[-1], pend[-1])

    def run(self, policy, n_samples: int, *, info: dict | None = None) -> RunLog:
        """``n_samples`` hold intervals (``n_samples + 1`` samples, as ``simulate``) of
        ``policy``; returns the log, whatever ended the run.  An unexpected exception is
        re-raised after the safe stop, with the log as its ``run_log`` attribute."""
        if not self.started:
            raise HardwareError("start the session before running it")
        q, lim, guard = self.qube, self.limits, self.guard
        clock = q.clock
        T = 1.0 / self.rate
        c_arm, c_pend = self.signs[0] * RAD_PER_COUNT, self.signs[1] * RAD_PER_COUNT
        v_max, arm_limit = lim.v_max, lim.arm_limit
        over_step, stall = lim.overspeed * T, lim.stall
        poll = max(1, round(lim.fault_poll * self.rate))
        rec = Recorder()
        add = (rec.t.append, rec.theta.append, rec.alpha.append, rec.voltage.append,
               rec.mode.append, rec.enc_arm.append, rec.enc_pend.append, rec.t_wall.append,
               rec.late.append, rec.compute.append)
        reason, detail, error = "t_final", "", None
        last_mode = MODE_SWING
        alpha_prev = 0.0
        t0 = 0.0
        cpu0 = time.process_time()
        gc_was = gc.isenabled()
        gc.disable()
        guard.in_loop = True
        try:
            for k in range(n_samples + 1):
                ea, ep = q.read()
                tr = clock.now()
                if k == 0:
                    t0 = tr
                due = t0 + k * T
                q.feed()
                theta = ea * c_arm
                alpha = ep * c_pend
                stop = None
                if guard.reason is not None:
                    stop = ("interrupted", f"{guard.name} at sample {k}")
                elif arm_limit > 0.0 and abs(theta) > arm_limit:
                    stop = ("arm_limit", f"|theta| = {math.degrees(abs(theta)):.1f} deg > "
                                         f"{math.degrees(arm_limit):g} deg at sample {k}")
                elif k > 0 and abs(alpha - alpha_prev) > over_step:
                    stop = ("overspeed", f"|alpha'| = {abs(alpha - alpha_prev) / T:.1f} rad/s > "
                                         f"{lim.overspeed:g} rad/s at sample {k}")
                elif k % poll == 0:
                    flags = q.faults()
                    if any(flags):
                        stop = ("amplifier_fault", ", ".join(
                            n for n, f in zip(FAULT_NAMES, flags, strict=True) if f)
                            + f" at sample {k}")
                if stop is None and tr - due > stall:
                    stop = ("hil_error", f"the loop stalled: sample {k} read "
                                         f"{(tr - due) * 1e3:.0f} ms late (limit "
                                         f"{stall * 1e3:.0f} ms)")
                if stop is not None:
                    reason, detail = stop
                    _zero(q)
                    td = clock.now()
                    mode = MODE_STOPPED if reason == "arm_limit" else last_mode
                    row = (policy.next_t(k), theta, alpha, 0.0, mode, ea, ep, tr - t0, td - due,
                           td - tr)
                    for f, val in zip(add, row, strict=True):
                        f(val)
                    break
                t, v, mode = policy(k, theta, alpha)
                if not -v_max <= v <= v_max:
                    if not math.isfinite(v):
                        reason, detail = "error", f"the controller gave {v} V at sample {k}"
                        _zero(q)
                        break
                    v = v_max if v > 0.0 else -v_max
                q.write(v)
                td = clock.now()
                row = (t, theta, alpha, v, mode, ea, ep, tr - t0, td - due, td - tr)
                for f, val in zip(add, row, strict=True):
                    f(val)
                alpha_prev = alpha
                last_mode = mode
        except KeyboardInterrupt:
            reason, detail = "interrupted", "KeyboardInterrupt" + (
                f" ({guard.name}, a second signal)" if guard.name else "")
        except HILFault as exc:
            reason, detail = "hil_error", str(exc)
        except ControllerError as exc:  # a Python controller failed: its one line
            reason, detail = "error", str(exc)
        except BaseException as exc:  # an unexpected error: stop safely, then re-raise it
            reason, detail, error = "error", f"{type(exc).__name__}: {exc}", exc
        finally:
            try:
                with holding_signals():  # a signal now is recorded only, so the log is kept
                    problems = q.safe_stop()
                    guard.in_loop = False
            finally:  # whatever happened above, collections run again
                if gc_was:
                    gc.enable()
        cpu = time.process_time() - cpu0
        sched = self.scheduling.describe() if self.scheduling else ""
        log = RunLog.build(rec, sensors=policy.sensors, rate=self.rate, catch=policy.catch,
                           stop_reason=reason, stop_detail=detail,
                           info={"board": q.board, "watchdog": q.watchdog,
                                 "cpu_s": cpu, "scheduling": sched,
                                 "stop_problems": list(problems),
                                 **(info or {})})
        if error is not None:
            error.run_log = log
            raise error
        return log


def _zero(q: Qube) -> None:
    """0 V at once on a stop (the safe stop follows and writes it again)."""
    try:
        q.write(0.0)
    except Exception:  # the safe stop retries and reports it
        pass

