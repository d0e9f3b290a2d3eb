"""Building a sweep definition from options and checking every swept value before any work."""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable

import numpy as np

from furuta._inputs import (  # noqa: F401  (also imported from here)
    MAX_RUN_SAMPLES,
    sample_count,
)
from furuta.constants import DEFAULT_RATE
from furuta.control.gains import ControllerError
from furuta.control.registry import voltage_problem
from furuta.plant.params import ParameterError
from furuta.sim.metrics import check_initial_state
from furuta.sim.sensors import SensorError
from furuta.studies.sweep.definition import (
    MC_DEFAULT,
    MC_PREFIX,
    SENSOR_INTEGERS,
    X0_NAMES,
    GridDim,
    SampleDim,
    SweepDefinition,
    SweepError,
    kind_of,
    plant_field,
    sensor_value,
)
from furuta.studies.sweep.planned import Prepared as PlannedPrepared
from furuta.studies.sweep.prepare import prepared


def make_definition(*, controller: str = "tecs+lqr", plant: str = "paper",
                    preset: str = "qube-servo-2", sets: Iterable = (), fidelity: str = "ideal",
                    rate: float = DEFAULT_RATE, substeps: int = 1,
                    controller_plant: str = "paper", compensate_damping: bool = False,
                    fl_dp: float | None = None, controller_preset: str | None = None,
                    margin: float | None = None, gains: dict | None = None,
                    x0=(0.0, 0.1, 0.0, 0.0), t_final: float = 10.0,
                    grid: Iterable[GridDim] = (), sample: Iterable[SampleDim] = (),
                    samples: int | None = None, seed: int = 0, mc: float | None = None,
                    chunk_size: int | None = None, check: bool = True) -> SweepDefinition:
    """A validated :class:`SweepDefinition`; ``mc`` adds ``mc_<p>`` sample dimensions for the
    parameters :data:`MC_DEFAULT` not sampled already (a parameter swept directly, ``p`` rather
    than ``mc_p``, cannot be perturbed too).  Raises :class:`SweepError`.  With
    ``check=False`` only the definition's own consistency is checked, not the values against
    the plant, the controller and the sensors (:func:`check_values`, which costs up to a few
    hundred controller designs): the command line checks the size of the work in between.
    ``margin`` is the voltage margin of ``traj+lqr`` (``--margin``), whose plans are made when
    the runs need them (:meth:`furuta.studies.sweep.planned.Prepared.plan_all` makes them
    all at once)."""
    grid, sample = list(grid), list(sample)
    if mc is not None and 0 < mc < 100:
        given = {s.name for s in sample}
        direct = {d.name for d in (*grid, *sample)} & set(MC_DEFAULT)
        if direct:
            p = sorted(direct)[0]
            raise SweepError(f"--mc perturbs {p}, which is swept itself ({p}=...): sweep it as "
                             f"mc_{p}, or leave it out of the sweep")
        sample += [SampleDim(MC_PREFIX + p, -mc, mc) for p in MC_DEFAULT
                   if MC_PREFIX + p not in given]
    if sample and samples is None:
        raise SweepError("--sample and --mc need --samples N")
    defn = SweepDefinition(
        controller=controller, plant=plant, preset=preset,
        sets=tuple((k, float(v)) for k, v in sets), fidelity=fidelity, rate=float(rate),
        substeps=int(substeps), controller_plant=controller_plant,
        compensate_damping=bool(compensate_damping),
        gains=tuple((k, v) for k, v in (gains or {}).items() if v is not None),
        x0=tuple(float(v) for v in x0), t_final=float(t_final), grid=tuple(grid),
        sample=tuple(sample), samples=1 if samples is None else int(samples), seed=int(seed),
        mc=mc, fl_dp=None if fl_dp is None else float(fl_dp),
        controller_preset=controller_preset, margin=None if margin is None else float(margin),
        chunk_size=None if chunk_size is None else int(chunk_size))
    if check:
        check_values(defn)
    return defn


def check_voltages(defn: SweepDefinition, v_max: float) -> None:
    """Refuse a voltage gain (the constant ``voltage``, ``kick_voltage``), given or swept,
    beyond every voltage limit of the sweep (``v_max``, or the highest swept one): the
    amplifier would saturate it without a word."""
    top = max([v_max, *(v for d in defn.dims if d.name == "v_max" for v in d.extremes())])
    given = [(k, [v]) for k, v in defn.gains if isinstance(v, (int, float))]
    swept = [(d.name, d.extremes()) for d in defn.dims]
    for name, values in (*given, *swept):
        problem = voltage_problem(f"{name}=", name, max(values, key=abs), top)
        if problem:
            raise SweepError(problem)


def run_samples(defn: SweepDefinition, rate: float) -> int:
    """Hold intervals of one run at ``rate`` (as the batch kernel counts them)."""
    return sample_count(defn.t_final, rate)


def check_values(defn: SweepDefinition) -> None:
    """Reject values the plant, the controller or the sampler cannot take, before any work."""
    rate_swept = any(d.name == "rate" for d in defn.dims)
    if run_samples(defn, defn.max_rate) > MAX_RUN_SAMPLES:
        raise SweepError(f"--t-final {defn.t_final:g} s at {defn.max_rate:g} Hz is more than "
                         f"2**53 samples a run (the batch kernel's sample times and counts "
                         "stay exact up to that)")
    if not rate_swept and run_samples(defn, defn.rate) < 1:
        raise SweepError(f"--t-final {defn.t_final:g} s is shorter than one sample period at "
                         f"{defn.rate:g} Hz: every run would have no step")
    try:
        check_initial_state(defn.x0)
    except ValueError as exc:
        raise SweepError(f"x0: {exc}") from None
    for dim in defn.dims:
        if isinstance(dim, SampleDim) and not math.isfinite(dim.high - dim.low):
            raise SweepError(f"{dim.name}: HIGH - LOW must be finite")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            prep = prepared(defn)
    except (ParameterError, ControllerError, ValueError, ArithmeticError) as exc:
        raise SweepError(str(exc) or type(exc).__name__) from None
    check_voltages(defn, prep.params.v_max)
    for dim in defn.dims:
        name, kind = dim.name, kind_of(dim.name)
        values = dim.extremes()
        if kind == "rate":
            if min(values) <= 0:
                raise SweepError("rate values must be > 0")
            if run_samples(defn, min(values)) < 1:
                raise SweepError("t_final is shorter than one sample period at the lowest rate")
        elif kind == "x0":
            for v in values:
                x0 = list(defn.x0)
                x0[X0_NAMES.index(name)] = v
                try:
                    check_initial_state(x0)
                except ValueError as exc:
                    raise SweepError(f"{name}={v:g}: {exc}") from None
        elif kind in ("plant", "mc"):
            field = plant_field(name)
            base = getattr(prep.params, field)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for v in values:
                    value = base * (1.0 + v / 100.0) if kind == "mc" else v
                    try:
                        prep.params.with_(**{field: value})
                    except (ParameterError, ArithmeticError) as exc:
                        raise SweepError(f"{name}={v:g}: {exc}") from None
        elif kind == "sensor":
            if name in SENSOR_INTEGERS:
                if not isinstance(dim, GridDim):
                    raise SweepError(f"{name} takes whole numbers: sweep it with --param "
                                     f"{name}=START:STOP:N, not --sample")
                for v in dim.values():
                    sensor_value(name, v)  # every value: extremes() checks at most 101
            for v in values:
                try:
                    prep.sensor_row({name: v})
                except SensorError as exc:
                    raise SweepError(f"{name}={v:g}: {exc}") from None
        elif kind == "gain" and isinstance(prep, PlannedPrepared):  # margin, the plan's
            if not all(0.0 < v <= 1.0 for v in values):
                raise SweepError("margin values must be in (0, 1] (a share of the voltage "
                                 "limit)")
        elif kind == "gain":
            rows = []
            for v in values:
                try:
                    rows.append(prep.controller_row({name: v}))
                except (ControllerError, ValueError, ArithmeticError) as exc:
                    raise SweepError(f"{name}={v:g}: {exc}") from None
            if len(rows) > 1 and all(np.array_equal(rows[0], r) for r in rows[1:]):
                raise SweepError(f"{name} has no effect on controller {defn.controller}: "
                                 "sweep a gain it uses")
    if isinstance(prep, PlannedPrepared):  # every value is fine: count the plans it needs
        prep.plan_settings()
