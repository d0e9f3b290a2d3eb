"""A sweep's prepared inputs when its controller is designed on parameters of its own
(``--controller-preset``), and the computation of one chunk.

:class:`~furuta.studies.sweep.inputs.Prepared` designs the controller on the sweep's preset
with its ``--set`` changes.  A definition with ``controller_preset`` gets :class:`Prepared`
here instead, whose one difference is :meth:`Prepared.model_for`: the controller's model (its
feedback linearization and the LQR designed on it) comes from that preset while the plant
follows the sweep's own preset, ``--set`` and swept parameters.  A sweep of ``traj+lqr``
gets :class:`furuta.studies.sweep.planned.Prepared` (its plans).  Every other definition gets
exactly the object of :func:`furuta.studies.sweep.inputs.prepared`, so its runs are unchanged.

(This lives apart from ``inputs.py`` because an edit of that compiled module recompiles every
kernel; folded into ``inputs.Prepared`` the same logic is one line of its ``__init__``.)
"""

from __future__ import annotations

import json
import warnings
from functools import lru_cache

import numpy as np

from furuta import __version__
from furuta.control.feedback_linearization import controller_model, fl_dp_params
from furuta.plant.dynamics import plant_array
from furuta.plant.params import changed_preset_file, get_preset
from furuta.sim.batch import run_batch
from furuta.studies.sweep.definition import SweepDefinition, SweepError
from furuta.studies.sweep.inputs import KERNEL_LOCK
from furuta.studies.sweep.inputs import Prepared as PlantPrepared
from furuta.studies.sweep.inputs import prepared as plant_prepared
from furuta.studies.sweep.planned import TRAJ_LQR
from furuta.studies.sweep.planned import Prepared as PlannedPrepared


class Prepared(PlantPrepared):
    """:class:`furuta.studies.sweep.inputs.Prepared` with the controller designed on
    ``defn.controller_preset`` (without the sweep's ``--set`` changes, which describe the
    plant)."""

    def __init__(self, defn: SweepDefinition):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.design = get_preset(defn.controller_preset)
        super().__init__(defn)

    def model_for(self, fl_dp: float | None) -> np.ndarray:
        params, compensate = fl_dp_params(self.design, fl_dp, self.defn.compensate_damping)
        return controller_model(plant_array(params, self.defn.controller_plant), compensate)


def check_preset_files(defn: SweepDefinition) -> None:
    """Refuse to compute a sweep whose preset file no longer holds the values it was defined
    with (the file was edited, or another file lies at that path on a worker)."""
    path = changed_preset_file((defn.preset, defn.preset_digest),
                               (defn.controller_preset, defn.controller_preset_digest))
    if path is not None:
        raise SweepError(f"the preset file {path} has changed since this sweep was defined: its "
                         "runs would mix two plants")


@lru_cache(maxsize=4)
def prepared(defn: SweepDefinition) -> PlantPrepared:
    """The prepared inputs of a definition (kept for the next chunks of the same sweep), once
    its preset files are checked against the values it was defined with; a sweep of
    ``traj+lqr`` gets the prepared inputs of :mod:`furuta.studies.sweep.planned` (its plans
    are made on first use, and kept with them)."""
    check_preset_files(defn)
    if defn.controller == TRAJ_LQR:
        return PlannedPrepared(defn)
    return plant_prepared(defn) if defn.controller_preset is None else Prepared(defn)


def compute_chunk(defn_json: str, k: int) -> np.ndarray:
    """Metrics ``(n, N_MET)`` of chunk ``k`` of the sweep whose canonical JSON is ``defn_json``
    (on this machine or a Dask worker)."""
    version = json.loads(defn_json).get("furuta_version")
    if version != __version__:
        raise RuntimeError(f"this worker runs furuta {__version__}, the sweep was defined with "
                           f"furuta {version}")
    defn = SweepDefinition.from_json(defn_json)
    first, stop = defn.chunk_range(k)
    prep = prepared(defn)
    (x0, plants, ctrls, sens, seeds, rate), _, _ = prep.arrays(first, stop)
    tables = prep.tables(first, stop)
    with KERNEL_LOCK, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_batch(x0, plants, ctrls, sens, seeds=seeds, rate=rate,
                         t_final=defn.t_final, substeps=defn.substeps, tables=tables,
                         allow_long=True)  # bounded by the sweep's own check
