"""Simulation: sensors and fidelity presets, the per-sample closed loop, metrics, results, the
single run, the batch engine and the one-sample stepper.

Depends on :mod:`furuta.control` and :mod:`furuta.plant`.
"""

from furuta import _configure_cache

_configure_cache()  # numba's cache folder, before any compiled function is defined

from furuta.sim.batch import metrics_table, run_batch  # noqa: E402
from furuta.sim.fidelity import FIDELITY, apply_fidelity  # noqa: E402
from furuta.sim.metrics import METRIC_KEYS, N_MET  # noqa: E402
from furuta.sim.result import Result, SimulationError  # noqa: E402
from furuta.sim.sensors import IDEAL, QUBE, QUBE_PYTHON, Sensors  # noqa: E402
from furuta.sim.single import simulate  # noqa: E402
from furuta.sim.stepper import ClosedLoop  # noqa: E402

__all__ = [
    "ClosedLoop", "FIDELITY", "IDEAL", "METRIC_KEYS", "N_MET", "QUBE", "QUBE_PYTHON", "Result",
    "Sensors", "SimulationError", "apply_fidelity", "metrics_table", "run_batch", "simulate",
]
