"""The robustness study's rows of Python controllers: every sample stepped from Python.

A Python controller (:mod:`furuta.control.external`: a learned policy, any ``f(t, y) ->
volts``) runs inside the same compiled supervisor as every other controller -- its safety
stop, its hand-over to the LQR for ``NAME+lqr``, its metrics -- but the compiled batch engine
cannot call it, so each of the study's samples is one run stepped from Python
(:func:`furuta.sim.single.stepped_metrics`, the run ``simulate(engine="python")`` records):
the same plants, starts, sample rates, noise seeds, sensors and 20 s as the batch rows, and
raw metric rows in the batch engine's layout, so :func:`~furuta.studies.robustness.study.summarize`
reads them as it reads the others.  About 10 us a sample plus the controller's own time: a
200-sample row at 500 Hz and 1 kHz takes a minute or two on one core.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from furuta.control.external import Held, python_law_of
from furuta.control.supervisor import Supervisor
from furuta.plant.uncertainty.v1 import T_FINAL, UncertaintySet
from furuta.sim.metrics import N_MET
from furuta.sim.sensors import Sensors
from furuta.sim.single import stepped_metrics


def check_stepped(controller: Supervisor, rates, sensors: Sensors) -> None:
    """Let a Python controller refuse the sample ``rates`` or the ``sensors`` before any run
    (its ``check_run`` and rate, :class:`~furuta.control.external.Held`; a ControllerError)."""
    law = python_law_of(controller)
    for r in np.unique(rates) if law is not None else ():
        Held(law.controller, float(r), sensors)


def run_stepped(controller: Supervisor, samples: UncertaintySet, plant: str, sensors: Sensors,
                t_final: float = T_FINAL, progress: Callable[[int], None] | None = None
                ) -> np.ndarray:
    """Raw metrics ``(len(samples), N_MET)`` of ``controller`` (a Supervisor carrying its
    model) on every sample of ``samples`` on the ``plant`` structure (``"paper"`` or
    ``"rigid"``), one run stepped from Python each (every rate checked first,
    :func:`check_stepped`); ``progress(i)`` after run ``i``."""
    check_stepped(controller, samples.rate, sensors)
    met = np.empty((len(samples), N_MET))
    for i in range(len(samples)):
        met[i] = stepped_metrics(controller, params=samples.params[i], plant=plant,
                                 x0=samples.x0[i], t_final=t_final,
                                 rate=float(samples.rate[i]), substeps=int(samples.substeps[i]),
                                 sensors=sensors, seed=int(samples.seeds[i]))
        if progress is not None:
            progress(i + 1)
    return met


def progress_lines(on: bool, what: str, n: int, say: Callable[[str], None]
                   ) -> Callable[[int], None] | None:
    """A ``progress`` callback of :func:`run_stepped` that says ``what: i/n`` every tenth."""
    if not on:
        return None
    step = max(1, n // 10)

    def tell(i: int) -> None:
        if i % step == 0 or i == n:
            say(f"  {what}: {i}/{n}")
    return tell
