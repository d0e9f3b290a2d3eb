"""Any Python controller as a row of the robustness study: :func:`policy_study`.

A learned policy, or any law written in Python, is a callable ``f(t, y) -> volts`` of the
*measurement* ``y = [theta, alpha, theta', alpha']`` (alpha = pi upright), or an object with
``step(t, y)`` (and ``reset()``, ``rate``; :mod:`furuta.control.external`).  :func:`policy_study`
runs it inside the compiled supervisor of every other controller on the study's samples (the
same :func:`~furuta.studies.robustness.study.uncertainty_set` sampler, seed, plants, sample
rates, noise seeds, ``realistic`` sensors and 20 s runs as ``furuta robustness``), one run
stepped from Python per sample (:func:`~furuta.studies.robustness.stepped.run_stepped`), and
summarizes the runs with the study's own :func:`~furuta.studies.robustness.study.summarize`,
so its row sits in the same table (:func:`~furuta.studies.robustness.report.markdown_table`).

* **Control rate.**  The study's loop runs at 500 Hz or 1 kHz (half of the samples each).  A
  policy trained at a lower rate (the environments' default is 100 Hz) is called at every
  ``loop_rate / control_rate``-th sample, starting with the first, and its voltage is held in
  between (5 samples at 500 Hz, 10 at 1 kHz for a 100 Hz policy): ``control_rate``, or the
  controller's own ``rate``.  The measurement it sees is the one of that sample: the
  ``realistic`` sensors (2048-count encoders, 50 rad/s velocity filters run at the loop rate).
* **Safety stop and metrics.**  The supervisor's: 0 V latched once the measured ``|theta|``
  exceeds its arm limit (135 deg, status ``arm_limit``), and the metrics every engine
  accumulates.  Without ``lqr`` the controller has no modes, so the catch time is the first
  sample within ``catch`` (0.2 rad) of upright and ``catches``/``falls`` stay 0; with ``lqr``
  the supervisor hands over to the balance LQR there, as ``NAME+lqr`` does.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import numpy as np

from furuta.constants import CATCH
from furuta.control.external import PythonLaw, is_python_controller
from furuta.control.feedback_linearization import controller_model
from furuta.control.lqr import LQR
from furuta.control.supervisor import Supervisor
from furuta.plant.dynamics import plant_array
from furuta.plant.params import Params, get_preset
from furuta.plant.uncertainty.v1 import NOMINAL_PRESET, T_FINAL, UncertaintySet
from furuta.sim.sensors import Sensors
from furuta.studies.robustness.stepped import check_stepped, progress_lines, run_stepped
from furuta.studies.robustness.study import (
    DEFAULT_UNCERTAINTY,
    study_sensors,
    summarize,
    uncertainty_set,
)

Policy = Callable[[float, np.ndarray], float]


class _AtRate:
    """``policy`` with the control rate it is called at (None: every loop sample)."""

    def __init__(self, policy, rate: float | None):
        step = getattr(policy, "step", None)
        self.step = step if callable(step) else policy
        reset = getattr(policy, "reset", None)
        self.reset = reset if callable(reset) else (lambda: None)
        self.rate = rate if rate is not None else getattr(policy, "rate", None)
        check = getattr(policy, "check_run", None)
        if callable(check):
            self.check_run = check
        self.name = str(getattr(policy, "name", "") or getattr(policy, "__name__", "python"))


def supervised(policy, nominal: Params, *, control_rate: float | None = None,
               catch: float = CATCH, lqr: bool = False) -> Supervisor:
    """``policy`` in the supervisor (its stop and metrics; the LQR designed on ``nominal``'s
    model after the catch with ``lqr``), at ``control_rate`` (None: its own ``rate``, else
    every sample)."""
    if not is_python_controller(policy):
        raise TypeError(f"policy must be a callable f(t, y) -> volts, got {policy!r}")
    pm = controller_model(plant_array(nominal, "paper"))
    return Supervisor(swing=PythonLaw(controller=_AtRate(policy, control_rate)),
                      balance=LQR.design(pm) if lqr else None, catch=catch, model=pm)


def run_policy(policy: Policy | Supervisor, samples: UncertaintySet, plant: str,
               sensors: Sensors, t_final: float = T_FINAL, control_rate: float | None = None,
               catch: float = CATCH, progress: Callable[[int], None] | None = None,
               nominal: Params | None = None) -> np.ndarray:
    """Raw metrics ``(len(samples), N_MET)`` of ``policy`` on every sample of ``samples`` on
    the ``plant`` structure (``"paper"`` or ``"rigid"``), one run stepped from Python each.
    ``policy`` is a Python controller (put in the supervisor here; ``reset()``, if it has one,
    is called before every run) or a ready :class:`Supervisor` carrying its model."""
    if isinstance(policy, Supervisor):
        ctrl = policy
    else:
        ctrl = supervised(policy, nominal or get_preset(NOMINAL_PRESET),
                          control_rate=control_rate, catch=catch)
    return run_stepped(ctrl, samples, plant, sensors, t_final, progress)


def policy_study(policy: Policy, label: str, *, n_samples: int = 200, seed: int = 0,
                 uncertainty: str = DEFAULT_UNCERTAINTY, plants: Sequence[str] = ("paper", "rigid"),
                 control_rate: float | None = None, t_final: float = T_FINAL,
                 nominal: Params | None = None, catch: float = CATCH, lqr: bool = False,
                 progress: bool = True) -> tuple[list[dict], dict[str, np.ndarray]]:
    """The study's rows of ``policy`` (one per plant) on the samples ``furuta robustness
    --samples n_samples --seed seed --uncertainty uncertainty`` draws, and the raw metrics by
    plant.  With ``lqr`` the balance LQR (designed on the set's nominal model) takes over within
    ``catch`` of upright, as ``NAME+lqr`` does.  Rows have :func:`summarize`'s fields (success,
    failure modes, catch and settle times, max|theta|, peak voltage, integral of V^2),
    ``label``, ``controller`` (``"python"``, or ``"python+lqr"``), ``plant`` and
    ``control_rate``."""
    if int(n_samples) != n_samples or n_samples < 1:
        raise ValueError(f"n_samples must be a positive integer, got {n_samples!r}")
    if not plants or any(p not in ("paper", "rigid") for p in plants):
        raise ValueError(f"plants must be 'paper' and/or 'rigid', got {list(plants)!r}")
    sample, centre, _ = uncertainty_set(uncertainty, nominal)
    ctrl = supervised(policy, centre, control_rate=control_rate, catch=catch, lqr=lqr)
    samples = sample(int(n_samples), seed)
    sensors = study_sensors()
    check_stepped(ctrl, samples.rate, sensors)  # before the first plant's runs
    rows, metrics = [], {}
    for kind in plants:
        say = progress_lines(progress, f"{label}, {kind}", len(samples), _say)
        met = run_stepped(ctrl, samples, kind, sensors, t_final, say)
        metrics[kind] = met
        row = {"label": label, "controller": "python+lqr" if lqr else "python", "plant": kind,
               "control_rate": ctrl.swing.controller.rate, **summarize(met)}
        rows.append(row)
        if progress:
            _say(f"  {kind:5s} {label:30s} success {row['success_rate']:6.1%} "
                 f"({row['successes']}/{row['n']})")
    return rows, metrics


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)
