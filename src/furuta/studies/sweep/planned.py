"""The inputs of a sweep of ``traj+lqr``, the controller planned before the run
(docs/tracking.md): one plan for each distinct sample rate, voltage margin and sensor chain
among the sweep's runs, each run given the table of its plan.

A plan depends on the controller's model (the sweep's preset with its ``--set`` changes, or
``--controller-preset``; swept plant parameters change the plant only), the run's rate, the
margin (``--margin``, or a swept ``margin``) and what the observer reads of the sensor chain
(:func:`plan_sensors`).  :meth:`Prepared.plan_settings` lists the distinct plans without
making any, so that their number is checked first (at most :data:`MAX_PLANS`); :class:`Prepared`
makes each plan once (a plan solve of a few seconds, then loaded from the design cache of
``furuta.studies.optimal.tracking``) and hands every run its table.  The packed controller row
holds no plan, so it is the same for every run.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import warnings
from collections.abc import Callable

import numpy as np

from furuta.constants import TRACKING_MARGIN
from furuta.plant.params import get_preset
from furuta.sim.sensors import Sensors
from furuta.studies.sweep.definition import (
    SENSOR_NAMES,
    GridDim,
    SweepDefinition,
    SweepError,
    sensor_value,
)
from furuta.studies.sweep.inputs import Prepared as PlantPrepared

#: the controller planned before the run
TRAJ_LQR = "traj+lqr"
#: the most plans one sweep makes (each is a plan solve of a few seconds the first time)
MAX_PLANS = 16
#: the swept names that can change a plan (a sensor field changes it if the observer reads it)
PLAN_DIMS = ("rate", "margin", *SENSOR_NAMES)
#: enumerating more combinations than this to count the distinct plans is not worth it
_COUNT_LIMIT = 10**5


def plan_sensors(sensors: Sensors) -> tuple:
    """What a plan reads of a sensor chain: the observer's measurement matrix and noise
    (``furuta.studies.optimal.tracking.design._measurement``), as a hashable key."""
    from furuta.studies.optimal.tracking.design import _measurement  # lazy: imports CasADi

    C, V = _measurement(sensors)
    return C.tobytes(), V.tobytes()


def _plan_dims(defn: SweepDefinition):
    return [d for d in defn.dims if d.name in PLAN_DIMS]


def plan_bound(defn: SweepDefinition) -> int:
    """The number of plans the sweep needs at most: the product of the values of its swept
    rate, margin and sensor axes (a sampled axis has one value per replicate)."""
    dims = _plan_dims(defn)
    n = math.prod(int(d.n) for d in dims if isinstance(d, GridDim))
    return n * (defn.samples if any(not isinstance(d, GridDim) for d in dims) else 1)


class Prepared(PlantPrepared):
    """:class:`furuta.studies.sweep.inputs.Prepared` for ``traj+lqr``: its runs' tables are
    the plans of their rate, margin and sensor chain (:meth:`plan`), made on first use."""

    def __init__(self, defn: SweepDefinition):
        # shared with shallow copies (furuta.studies.sweep.table reads the inputs of a copy):
        # the plans, their tables, the keys of the runs' values and the packed row
        self._plans: dict[tuple, object] = {}
        self._tables: dict[tuple, np.ndarray] = {}
        self._keys: dict[tuple, tuple] = {}
        self._row: dict[str, np.ndarray] = {}
        super().__init__(defn)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.model = (self.nominal if defn.controller_preset is None
                          else get_preset(defn.controller_preset))

    @property
    def base_ctrl(self) -> np.ndarray:
        """The packed controller: one row for every run (the plan is in the table), taken from
        the first plan made (the first run's if none is made yet)."""
        if "row" not in self._row:
            cols = self._plan_columns(0, 1)
            self.plan({k: float(v[0]) for k, v in cols.items()})
        return self._row["row"]

    @base_ctrl.setter
    def base_ctrl(self, _value) -> None:
        pass  # the base class's __init__ packs a controller: this one's comes from its plans

    def controller_row(self, changes: dict) -> np.ndarray:
        """:attr:`base_ctrl`, whatever the swept values (a swept margin is in the table)."""
        if not hasattr(self, "model"):  # the base class's __init__: no plan can be made yet
            return np.zeros(0)
        return self.base_ctrl

    # -- plans -------------------------------------------------------------------------------
    def settings(self, values: dict) -> tuple[float, float, Sensors]:
        """``(rate, margin, sensors)`` of a run whose swept values are ``values``."""
        d = self.defn
        rate = float(values.get("rate", d.rate))
        margin = float(values.get("margin", TRACKING_MARGIN if d.margin is None else d.margin))
        fields = {k: sensor_value(k, v) for k, v in values.items() if k in SENSOR_NAMES}
        return rate, margin, dataclasses.replace(self.sensors, **fields)

    def key(self, values: dict) -> tuple:
        """The plan's key of a run whose swept values are ``values``."""
        raw = tuple(sorted(values.items()))
        k = self._keys.get(raw)
        if k is None:
            rate, margin, sensors = self.settings(values)
            k = self._keys[raw] = (rate, margin, plan_sensors(sensors))
        return k

    def plan_settings(self) -> list[dict]:
        """The swept values of one run for each distinct plan of the sweep, in run order
        (:class:`SweepError` when there are more than :data:`MAX_PLANS`)."""
        d = self.defn
        dims = _plan_dims(d)
        bound = plan_bound(d)
        if bound > _COUNT_LIMIT:
            self._too_many(f"up to {bound:,}")
        grid = [(g.name, np.unique(g.values())) for g in dims if isinstance(g, GridDim)]
        sampled = [s.name for s in dims if not isinstance(s, GridDim)]
        reps = self.inputs(0, d.samples) if sampled else {}
        out: dict[tuple, dict] = {}
        for point in itertools.product(*(v for _, v in grid), range(d.samples) if sampled
                                       else [0]):
            values = {name: float(v) for (name, _), v in zip(grid, point, strict=False)}
            values.update({s: float(reps[s][point[-1]]) for s in sampled})
            out.setdefault(self.key(values), values)
        if len(out) > MAX_PLANS:
            self._too_many(str(len(out)))
        return list(out.values())

    def _too_many(self, count: str) -> None:
        dims = _plan_dims(self.defn)
        names = [d.name for d in dims]
        swept = " and ".join([", ".join(names[:-1]), names[-1]] if len(names) > 1 else names)
        grid = [d.name for d in dims if isinstance(d, GridDim)]
        fix = [f"give fewer values of {', '.join(grid)}"] if grid else []
        if len(grid) < len(dims):
            fix.append("fewer --samples (each sample draws its own "
                       f"{', '.join(d.name for d in dims if d.name not in grid)})")
        raise SweepError(f"this sweep of {TRAJ_LQR} needs {count} plans (one for each "
                         f"distinct {swept} among its runs, a plan solve of seconds each); a "
                         f"sweep makes at most {MAX_PLANS}: {', or '.join(fix)}")

    def plan(self, values: dict):
        """The controller planned for a run whose swept values are ``values`` (made once)."""
        k = self.key(values)
        ctrl = self._plans.get(k)
        if ctrl is None:
            from furuta.studies.optimal.tracking import traj_lqr_controller  # lazy: CasADi

            rate, margin, sensors = self.settings(values)
            ctrl = traj_lqr_controller(self.model, rate=rate, sensors=sensors, margin=margin)
            self._plans[k] = ctrl
            self._row.setdefault("row", ctrl.pack())
        return ctrl

    def plan_all(self, report: Callable[[int, int, tuple], None] | None = None) -> int:
        """Make every plan of the sweep, calling ``report(i, n, (rate, margin, sensors))``
        before plan ``i`` of ``n``; returns their number."""
        todo = self.plan_settings()
        for i, values in enumerate(todo):
            if report is not None:
                report(i, len(todo), self.settings(values))
            self.plan(values)
        return len(todo)

    @property
    def plans(self) -> int:
        """The plans made so far."""
        return len(self._plans)

    # -- inputs of a range of runs ---------------------------------------------------------------
    def _plan_columns(self, first: int, stop: int) -> dict[str, np.ndarray]:
        return {k: v for k, v in self.inputs(first, stop).items() if k in PLAN_DIMS}

    def tables(self, first: int, stop: int) -> list[np.ndarray]:
        """The table of each of runs ``first .. stop-1``: its plan's."""
        cols = self._plan_columns(first, stop)
        out = []
        for i in range(stop - first):
            values = {k: float(v[i]) for k, v in cols.items()}
            k = self.key(values)
            table = self._tables.get(k)
            if table is None:  # one array per plan, shared by its runs
                table = self._tables[k] = self.plan(values).table(k[0])
            out.append(table)
        return out
