r"""One page's experiment: its messages, its run, its frames.

A :class:`Client` belongs to one WebSocket connection.  It holds the page's checked settings,
their plan (built by the lab's planner: the checks of ``furuta simulate`` or ``furuta run``), and
either a simulation (:class:`~furuta.lab.simrun.SimRun`, stepped here, in the server's event
loop) or a QUBE run (:class:`~furuta.lab.hwrun.HwRun`, in its own thread).  Each display frame
(:meth:`Client.tick`) steps the simulation to where the client's clock says, ``speed``
simulated seconds per wall-clock second, within a work budget, and sends the new points.

The work a page can ask for is bounded: at most :data:`WORK_PER_S` units a wall-clock second,
a sample costing ``10 + substeps`` units of about 1 us (measured with the plot points: 9.4 us a
sample with 1 substep, 12.9 us with 10), so at most about 0.3 s of CPU a second per page; at
most :data:`MESSAGES_PER_S` messages a second (a burst of twice that); runs of at most 60 s at
5 kHz (:mod:`furuta.lab.protocol`).
"""

from __future__ import annotations

import json
import math
import os
import secrets
import tempfile
import time
from collections.abc import Awaitable, Callable, Iterable
from dataclasses import dataclass

import numpy as np

from furuta.control.gains import ControllerError
from furuta.hardware.device import HardwareError
from furuta.lab.hwrun import HwPlan, HwRun
from furuta.lab.protocol import Message, ProtocolError, Settings, parse
from furuta.lab.simrun import SimPlan, SimRun, upright_energy, verdict

#: work a page may ask for per wall-clock second (a simulated sample costs 10 + substeps)
WORK_PER_S = 300_000
#: messages a page may send per second (and a burst of twice as many)
MESSAGES_PER_S = 50
#: the longest wall-clock step of a client's clock [s] (a stalled server does not jump ahead)
MAX_TICK = 0.25


class PlanError(ValueError):
    """Settings that the command's checks refuse (one line, shown on the page)."""


@dataclass
class LabConfig:
    """What the lab serves.

    ``reads(controller)``: the gain keys a controller reads; ``plan_sim(settings)``: the checked
    simulation (:class:`~furuta.lab.simrun.SimPlan`) or :class:`PlanError`; ``plan_hw``: the
    same for a QUBE run (:class:`~furuta.lab.hwrun.HwPlan`), None without ``--hardware``.
    """

    reads: Callable[[str], Iterable[str]]
    plan_sim: Callable[[Settings], SimPlan]
    plan_hw: Callable[[Settings], HwPlan] | None = None
    hardware: str | None = None
    #: the presets a page may pick (:func:`~furuta.lab.protocol.preset_choices`; None: the
    #: built-in ones) and the settings a page starts from (None: ``DEFAULT_SETTINGS``)
    presets: dict | None = None
    defaults: Settings | None = None
    fps: float = 30.0
    max_clients: int = 8
    hosts: tuple[str, ...] = ("127.0.0.1", "localhost")


def _floats(a) -> list:
    """Numbers for the page; ``None`` where not finite (JSON has no nan)."""
    a = np.asarray(a, dtype=float)
    if np.all(np.isfinite(a)):
        return a.tolist()
    return [float(v) if math.isfinite(v) else None for v in a.tolist()]


def _number(v) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _clean(obj):
    """``obj`` with every non-finite float as ``None`` (a diverged run's final state)."""
    if isinstance(obj, float):
        return _number(obj)
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    return obj


class Client:
    """One page: settings, plan, run, and the messages to and from it."""

    def __init__(self, config: LabConfig, send: Callable[[str], Awaitable[None]],
                 claim: Callable[[Client, bool], bool],
                 clock: Callable[[], float] = time.monotonic):
        self.config = config
        self.clock = clock
        self._send = send
        self._claim = claim  # claim(client, take): the one QUBE, one page at a time
        self.token = secrets.token_urlsafe(16)
        self.settings: Settings | None = None
        self.sim: SimRun | None = None
        self.hw_plan: HwPlan | None = None
        self.hw: HwRun | None = None
        self.state = "idle"  # idle, ready, running, paused, ended
        self.speed = 1.0
        self._last = self.clock()
        self._tokens = 2.0 * MESSAGES_PER_S
        self._refill = self.clock()
        self._ended_sent = False

    # -- sending ----------------------------------------------------------------------------
    async def send(self, kind: str, **fields) -> None:
        await self._send(json.dumps({"type": kind, **fields}, allow_nan=False))

    async def error(self, message: str) -> None:
        await self.send("error", message=" ".join(str(message).split()))

    async def send_state(self) -> None:
        await self.send("state", state=self.state, speed=self.speed)

    # -- receiving --------------------------------------------------------------------------
    def _rate_ok(self) -> bool:
        now = self.clock()
        self._tokens = min(2.0 * MESSAGES_PER_S,
                           self._tokens + (now - self._refill) * MESSAGES_PER_S)
        self._refill = now
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True

    async def handle(self, text) -> None:
        """One message from the page: checked, then acted on; a refusal is an error message."""
        if not self._rate_ok():
            await self.error(f"too many messages: at most {MESSAGES_PER_S} a second")
            return
        try:
            msg = parse(text, self.config.reads, self.config.presets, self.config.defaults)
            await getattr(self, f"_on_{msg.type}")(msg)
        except (ProtocolError, PlanError, HardwareError) as exc:
            await self.error(str(exc))

    def _hw_busy(self) -> bool:
        return self.hw is not None and not self.hw.done

    async def _on_configure(self, msg: Message) -> None:
        s: Settings = msg.value
        if self._hw_busy():
            raise ProtocolError("the QUBE is running: stop it before changing the experiment")
        if s.target == "qube":
            if self.config.plan_hw is None:
                raise ProtocolError("this lab has no QUBE: start it with furuta lab --hardware "
                                    "virtual (or qube-servo-2, qube-servo-3)")
            plan = self.config.plan_hw(s)
            self.sim, self.hw_plan, self.hw = None, plan, None
            info = {"n": plan.n, "rate": plan.rate, "lines": list(plan.lines),
                    "virtual": plan.virtual, "hardware": plan.hardware,
                    "catch": float(plan.closed_loop.controller.catch),
                    "upright_energy": upright_energy(plan.plant_array),
                    "geometry": {"Lr": plan.params.Lr, "Lp": plan.params.Lp}}
        else:
            plan = self.config.plan_sim(s)
            self.sim, self.hw_plan, self.hw = SimRun(plan), None, None
            info = {"n": plan.n, "rate": plan.rate, "catch": self.sim.catch,
                    "upright_energy": self.sim.upright_energy,
                    "geometry": {"Lr": plan.params.Lr, "Lp": plan.params.Lp}}
        self.settings = s
        self.state = "ready"
        self._ended_sent = False
        await self.send("configured", settings=s.as_json(), command=list(plan.command),
                        warnings=list(plan.warnings), target=s.target, **info)
        await self.send_state()

    async def _on_start(self, msg: Message) -> None:
        if self.state == "idle":
            raise ProtocolError("configure the experiment before starting it")
        if self.hw_plan is not None:
            await self._start_qube(msg)
            return
        if self.state == "ended":
            self.sim.reset()
            await self.send("reset")
        self._ended_sent = False
        self.state = "running"
        self._last = self.clock()
        await self.send_state()

    async def _start_qube(self, msg: Message) -> None:
        if self._hw_busy():
            return
        plan = self.hw_plan
        if not plan.virtual and not msg.confirm:
            raise ProtocolError("a run on the real QUBE must be confirmed on the page first")
        if not self._claim(self, True):
            raise ProtocolError("the QUBE is in use by another page: stop that run first")
        if self.hw is not None:
            await self.send("reset")
        self.hw = HwRun(plan)
        self._ended_sent = False
        self.hw.start()
        self.state = "running"
        await self.send_state()

    async def _on_pause(self, msg: Message) -> None:
        if self.hw_plan is not None:
            raise ProtocolError("a QUBE run cannot pause: stop it")
        if self.state == "running":
            self.state = "paused"
        await self.send_state()

    async def _on_reset(self, msg: Message) -> None:
        if self._hw_busy():
            raise ProtocolError("the QUBE is running: stop it first")
        if self.sim is not None:
            self.sim.reset()
        self.hw = None
        if self.state != "idle":
            self.state = "ready"
        self._ended_sent = False
        await self.send("reset")
        await self.send_state()

    async def _on_speed(self, msg: Message) -> None:
        self.speed = float(msg.value)
        await self.send_state()

    async def _on_poke(self, msg: Message) -> None:
        if self.sim is not None and self.state in ("running", "paused", "ready"):
            self.sim.poke(float(msg.value))
        elif self._hw_busy():
            self.hw.poke(float(msg.value))
        else:
            raise ProtocolError("nothing to poke: the run has ended")

    async def _on_stop(self, msg: Message) -> None:
        """The big stop: the QUBE's safe stop, or a pause of a simulation."""
        if self.hw is not None:
            self.hw.stop()
        elif self.state == "running":
            self.state = "paused"
            await self.send_state()

    # -- frames -----------------------------------------------------------------------------
    async def tick(self) -> None:
        """One display frame: step, then send what is new.  (A message handled while a frame
        is sent may replace the run: each step below keeps to the run it started with.)"""
        now = self.clock()
        dt, self._last = min(now - self._last, MAX_TICK), now
        if self.sim is not None and self.state == "running":
            sim = self.sim
            budget = max(1, int(WORK_PER_S / (10 + sim.plan.substeps) * dt))
            try:
                sim.advance(sim.t + self.speed * dt, budget)
            except ControllerError as exc:  # a Python controller failed: the run ends here
                self.state = "ended"
                await self.error(str(exc))
                await self.send_state()
                return
            await self._sim_frame(sim)
            if sim.done and self.sim is sim and self.state == "running":
                self.state = "ended"
                await self._sim_ended(sim)
        elif self.hw is not None and not self._ended_sent:
            await self._hw_frame(self.hw)

    async def _sim_frame(self, sim: SimRun) -> None:
        pts = sim.new_points()
        await self.send("frame", t=_number(sim.t), x=_floats(sim.x[:2]),
                        v=_number(sim.v_log[sim.k - 1]) if sim.k else 0.0, mode=sim.mode,
                        k=sim.k, n=sim.n, points={k: _floats(v) for k, v in pts.items()})

    async def _sim_ended(self, sim: SimRun) -> None:
        m = _clean(dict(sim.metrics()))
        self._ended_sent = True
        await self.send("ended", metrics=m, verdict=verdict(m), csv=f"/run/{self.token}.csv",
                        poked=bool(sim.pokes), reason=m["status"])
        await self.send_state()

    async def _hw_frame(self, hw: HwRun) -> None:
        done = hw.done  # before the rows are read: the last frame has every row
        th, al, v, mode = hw.latest()
        pts = hw.new_points()
        await self.send("frame", t=_number(hw.t), x=_floats([th, al]), v=_number(v), mode=mode,
                        k=len(hw.rows), n=hw.plan.n, phase=hw.phase,
                        points={k: _floats(v) for k, v in pts.items()})
        if not done or self.hw is not hw:
            return
        self._ended_sent = True
        self.state = "ended"
        self._claim(self, False)
        log = hw.log
        m = _clean(dict(log.metrics)) if log is not None else {}
        if log is not None:
            reason, detail = log.stop_reason, log.stop_detail
        else:  # no run: the QUBE did not open or start, or the stop came first
            reason = "error" if hw.error else "interrupted"
            detail = hw.error or "stopped before the run started"
        text = (verdict(m) if m and reason == "t_final" else
                f"stopped: {reason}" + (f" ({detail})" if detail else ""))
        if hw.error:
            await self.error(hw.error)
        await self.send("ended", metrics=m, verdict=text, reason=reason, detail=detail,
                        qube=hw.qube_state(), csv=f"/run/{self.token}.csv" if log else None,
                        summary=_summary(log), poked=False)
        await self.send_state()

    def close(self) -> None:
        """The page went away: a QUBE run stops (no page, no run)."""
        if self.hw is not None:
            self.hw.stop()
        self._claim(self, False)

    def csv(self) -> bytes | None:
        """The finished run's log (``None`` while it runs or before it)."""
        if self.sim is not None:
            return self.sim.csv() if self.sim.done else None
        if self.hw is not None and self.hw.done and self.hw.log is not None:
            return _log_csv(self.hw.log)
        return None


def _summary(log) -> dict:
    if log is None:
        return {}
    s = log.summary()
    return {k: s[k] for k in ("samples", "late_samples", "max_late_ms", "p99_compute_ms",
                              "watchdog", "stop_problems") if k in s}


def _log_csv(log) -> bytes:
    """A QUBE run's log in the format of ``furuta run --output LOG.csv`` (its own writer)."""
    with tempfile.TemporaryDirectory(prefix="furuta-lab-") as d:
        path = os.path.join(d, "run.csv")
        log.to_csv(path)
        with open(path, "rb") as f:
            return f.read()
