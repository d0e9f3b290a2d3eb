r"""A simulated run stepped a few samples at a time, for the page to watch.

:class:`SimRun` is the readable loop of ``simulate(engine="python")`` on the one-sample
stepping API: per sample one :meth:`~furuta.sim.stepper.ClosedLoop.step` (the compiled
per-sample function of every engine), then the hold interval with the simulator's own RK4
(:func:`furuta.sim.loop.integrate`, ``substeps`` steps) and its divergence check.  The loop
is planned for ``n`` hold intervals as ``simulate`` plans it, so an untouched run is the run
``furuta simulate`` computes, float for float, and :meth:`SimRun.csv` is its ``--output`` file
byte for byte (``tests/test_lab.py``).  A poke changes the state between two samples; the CSV
of a poked run is still the log of what ran, but no longer a ``furuta simulate`` run.

The caller decides how far to step (:meth:`SimRun.advance` takes a time and a sample budget):
the server steps each client's run to where its clock says, at most a bounded number of samples
per display frame.
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from furuta.control.supervisor import MODE_NAMES, Supervisor
from furuta.plant.dynamics import mass_matrix, plant_array
from furuta.plant.energy import pendulum_energy
from furuta.plant.params import Params
from furuta.sim.loop import integrate
from furuta.sim.metrics import check_divergence, metrics_dict
from furuta.sim.result import Result
from furuta.sim.sensors import Sensors
from furuta.sim.stepper import ClosedLoop

#: points per simulated second sent to the plots (every k-th sample; the CSV has them all)
PLOT_RATE = 250.0


@dataclass(frozen=True)
class SimPlan:
    """A checked simulation: what ``furuta simulate`` would run with the same options."""

    params: Params
    plant: str
    controller: Supervisor
    sensors: Sensors
    x0: tuple[float, float, float, float]
    rate: float
    n: int
    substeps: int
    seed: int
    command: tuple[str, ...] = ()
    warnings: tuple[str, ...] = ()


def poke_velocity(x, impulse: float, p) -> tuple[float, float, float, float]:
    """``x`` after an angular impulse ``impulse`` [N m s] on the pendulum joint: the generalized
    impulse ``(0, J)`` changes the velocities by ``M(alpha)^-1 (0, J)``, with the mass matrix
    of eq. (1) (:func:`furuta.plant.dynamics.mass_matrix`)."""
    m11, m12, m22 = mass_matrix(x[1], p)
    det = m11 * m22 - m12 * m12
    return (x[0], x[1], x[2] - m12 * impulse / det, x[3] + m11 * impulse / det)


def upright_energy(p) -> float:
    """The pendulum's energy at rest upright [J] (the swing-up's target)."""
    return float(pendulum_energy(math.pi, 0.0, p))


def verdict(metrics: dict) -> str:
    """One line on how the run ended, from its metrics."""
    if metrics["status"] == "diverged":
        return "the simulation diverged"
    if metrics["status"] == "arm_limit":
        return f"safety stop: the arm passed its limit at {metrics['arm_limit_at']:.3f} s"
    if metrics["caught_at"] is None:
        return "never reached upright: the pendulum is still hanging"
    if metrics["balanced"]:
        return f"swung up at {metrics['caught_at']:.3f} s and balanced"
    return f"caught at {metrics['caught_at']:.3f} s, but not balanced at the end"


class SimRun:
    """One client's simulation: the plan's closed loop, the plant, the log so far."""

    def __init__(self, plan: SimPlan):
        self.plan = plan
        self.n = plan.n
        self.loop = ClosedLoop(plan.controller, params=plan.params, plant=plan.plant,
                               sensors=plan.sensors, rate=plan.rate, seed=plan.seed,
                               n_samples=plan.n)
        self.p = plant_array(plan.params, plan.plant)
        self.catch = float(plan.controller.catch)
        self.upright_energy = upright_energy(self.p)
        self.stride = max(1, round(plan.rate / PLOT_RATE))
        m = plan.n + 2  # the samples, and the offending state of a diverged run
        self.t_log, self.x_log = np.zeros(m), np.zeros((m, 4))
        self.v_log, self.mode_log = np.zeros(m), np.zeros(m, dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        """Back to ``t = 0`` at the plan's initial state."""
        self.loop.reset()
        self.t = 0.0
        self.x = tuple(float(v) for v in self.plan.x0)
        self.k = 0  # samples logged
        self.done = False
        self.pokes: list[tuple[float, float]] = []
        self._poke = 0.0
        self._sent = 0  # samples already sent to the page

    def poke(self, impulse_mNms: float) -> None:
        """An angular impulse [mN m s] on the pendulum joint, applied before the next sample."""
        self._poke += impulse_mNms * 1e-3

    @property
    def mode(self) -> str:
        return MODE_NAMES[int(self.mode_log[self.k - 1])] if self.k else "swing"

    def advance(self, until: float, budget: int) -> int:
        """Step samples while ``t < until``, at most ``budget`` of them; the number stepped."""
        loop, p, substeps = self.loop, self.p, self.plan.substeps
        t_log, x_log, v_log, mode_log = self.t_log, self.x_log, self.v_log, self.mode_log
        met = loop.metrics_array()  # takes the divergence mark, as in simulate
        stepped = 0
        t, x, k = self.t, self.x, self.k
        while not self.done and stepped < budget and t < until:
            if self._poke:
                x = poke_velocity(x, self._poke, p)
                self.pokes.append((t, self._poke))
                self._poke = 0.0
            t_log[k], x_log[k] = t, x
            v = loop.step(t, x)
            h = loop.hold
            v_log[k], mode_log[k] = v, loop.mode_code
            k += 1
            stepped += 1
            if h == 0.0:  # the final sample holds nothing
                self.done = True
                break
            x = integrate(x, v, h, substeps, p)
            t += h
            if not check_divergence(x, t, met):
                t_log[k], x_log[k], v_log[k], mode_log[k] = t, x, np.nan, mode_log[k - 1]
                k += 1
                self.done = True
        self.t, self.x, self.k = t, x, k
        return stepped

    def metrics(self) -> dict:
        return metrics_dict(self.loop.metrics_array())

    def new_points(self) -> dict:
        """The samples logged since the last call, every ``stride``-th one, for the plots:
        ``t``, ``theta``, ``alpha``, ``v`` and the pendulum energy ``E``
        (:func:`furuta.plant.energy.pendulum_energy`)."""
        first = -(-self._sent // self.stride) * self.stride
        idx = np.arange(first, self.k, self.stride)
        if self.done and self.k and (not len(idx) or idx[-1] != self.k - 1):
            idx = np.append(idx, self.k - 1)  # always the final sample
        self._sent = self.k
        x = self.x_log[idx]
        return {"t": self.t_log[idx], "theta": x[:, 0], "alpha": x[:, 1], "v": self.v_log[idx],
                "E": pendulum_energy(x[:, 1], x[:, 3], self.p)}

    def result(self) -> Result:
        """The run so far as a :class:`~furuta.sim.result.Result`."""
        k = self.k
        return Result(t=self.t_log[:k], x=self.x_log[:k], voltage=self.v_log[:k],
                      mode=self.mode_log[:k], metrics=self.metrics(), params=self.plan.params,
                      plant=self.p)

    def csv(self) -> bytes:
        """The log in the format of ``furuta simulate --output X.csv``, written by the same
        writer (:meth:`furuta.sim.result.Result.to_csv`)."""
        with tempfile.TemporaryDirectory(prefix="furuta-lab-") as d:
            path = os.path.join(d, "run.csv")
            self.result().to_csv(path)
            with open(path, "rb") as f:
                return f.read()
