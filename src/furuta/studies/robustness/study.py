"""Running the robustness study: success, statistics, the grid of runs, one factor at a time."""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from furuta.constants import ARM_LIMIT_DEG, DEFAULT_RATE
from furuta.control.registry import DEFAULT_GAINS, is_python
from furuta.plant.dynamics import plant_array
from furuta.plant.params import Params, get_preset
from furuta.plant.uncertainty.sets import (  # noqa: F401  (re-exported: the study's sets)
    DEFAULT_UNCERTAINTY,
    UNCERTAINTY_SETS,
    uncertainty_set,
)
from furuta.plant.uncertainty.v1 import (
    ALPHA0_MAX,
    ARM_LIMIT,
    HOLD,
    NOMINAL_PRESET,
    RATES,
    RK4_STEP,
    T_FINAL,
    UncertaintySet,
)
from furuta.sim.batch import run_batch
from furuta.sim.fidelity import QS2_EFFECTS, V_COULOMB, apply_fidelity
from furuta.sim.metrics import (
    BALANCE_TOL,
    M_CAUGHT,
    M_LAST_BAD,
    M_MAX_TH,
    M_PEAK_V,
    M_STATUS,
    M_SUM_V2,
    M_T_END,
    STATUS_ARM_LIMIT,
    STATUS_DIVERGED,
    STATUS_OK,
)
from furuta.sim.sensors import IDEAL, QUBE, Sensors
from furuta.studies.robustness.bound import ratio_to_bound, sample_bounds
from furuta.studies.robustness.controllers import StudyController, study_controllers
from furuta.studies.robustness.stepped import check_stepped, progress_lines, run_stepped


def study_sensors() -> Sensors:
    """The study's sensors, whatever the set: the ``realistic`` chain (2048-count encoders,
    50 rad/s velocity filters) of docs/hardware-realism.md."""
    return apply_fidelity(get_preset(NOMINAL_PRESET), "realistic")[1]


# ---- success and statistics -------------------------------------------------------------------
def success_mask(met: np.ndarray, hold: float = HOLD) -> np.ndarray:
    """Boolean success per run (module docstring) from raw ``run_batch`` metrics."""
    met = np.atleast_2d(met)
    t_end = met[:, M_T_END]
    caught = met[:, M_CAUGHT]
    return ((met[:, M_STATUS] == STATUS_OK) & (met[:, M_MAX_TH] < ARM_LIMIT)
            & np.isfinite(caught) & (caught <= t_end - hold + 1e-9)
            & (met[:, M_LAST_BAD] <= t_end - hold + 1e-9))


def failure_modes(met: np.ndarray, hold: float = HOLD) -> dict[str, np.ndarray]:
    """Disjoint classes: success, arm_limit, diverged, not_caught, dropped (caught, not held)."""
    met = np.atleast_2d(met)
    ok = success_mask(met, hold)
    status = met[:, M_STATUS]
    arm = (status == STATUS_ARM_LIMIT) | ((status == STATUS_OK) & (met[:, M_MAX_TH] >= ARM_LIMIT))
    div = status == STATUS_DIVERGED
    caught = np.isfinite(met[:, M_CAUGHT]) & (met[:, M_CAUGHT] <= met[:, M_T_END] - hold + 1e-9)
    rest = ~ok & ~arm & ~div
    return {"success": ok, "arm_limit": arm & ~ok, "diverged": div & ~ok,
            "not_caught": rest & ~caught, "dropped": rest & caught}


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion ``k / n``."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    # at k = 0 and k = n the interval ends exactly at 0 and 1 (c - h and c + h are 0 and 1 in
    # exact arithmetic; rounding left 1 - 1e-16 above an observed rate of 1)
    return (0.0 if k == 0 else max(0.0, c - h), 1.0 if k == n else min(1.0, c + h))


def _quantiles(v: np.ndarray) -> dict[str, float | None]:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"median": None, "p10": None, "p90": None}
    q = np.quantile(v, [0.5, 0.1, 0.9])
    return {"median": float(q[0]), "p10": float(q[1]), "p90": float(q[2])}


def summarize(met: np.ndarray, hold: float = HOLD, bounds: np.ndarray | None = None) -> dict:
    """Success rate, failure modes, swing-up time, max|theta|, peak voltage and integral of
    V^2 statistics of a batch (times and effort over the successful runs); with ``bounds``
    (each run's time-optimal swing-up, :mod:`furuta.studies.robustness.bound`) also the
    swing-up (settle) time as a multiple of its run's bound."""
    modes = failure_modes(met, hold)
    n = met.shape[0]
    k = int(modes["success"].sum())
    lo, hi = wilson_interval(k, n)
    ok = modes["success"]
    return {
        "n": n, "successes": k, "success_rate": k / n, "ci95": [lo, hi],
        "modes": {m: int(v.sum()) for m, v in modes.items()},
        "swing_up_time": _quantiles(met[ok, M_CAUGHT]),
        "settle_time": _quantiles(met[ok, M_LAST_BAD]),
        "max_theta_deg": _quantiles(np.degrees(met[ok, M_MAX_TH])),
        "max_theta_deg_all": _quantiles(np.degrees(met[:, M_MAX_TH])),
        "peak_voltage": _quantiles(met[ok, M_PEAK_V]),
        "energy_v2": _quantiles(met[ok, M_SUM_V2]),
        **({} if bounds is None else {
            "bound": _quantiles(bounds), "unbounded": int(np.isnan(bounds).sum()),
            "bound_ratio": _quantiles(ratio_to_bound(met[ok, M_LAST_BAD], bounds[ok]))}),
    }


# ---- running ----------------------------------------------------------------------------------
def run_controller(c: np.ndarray, samples: UncertaintySet, plants: np.ndarray,
                   sensors: Sensors, t_final: float = T_FINAL,
                   table: np.ndarray | None = None) -> np.ndarray:
    """Raw metrics of every sample for one packed controller (one compiled batch call) and its
    table, if its law reads one."""
    return run_batch(samples.x0, plants, c, sensors.pack(), seeds=samples.seeds,
                     rate=samples.rate, t_final=t_final, substeps=samples.substeps,
                     tables=table, allow_long=True)  # the study's size is checked by its command


def per_run_tables(tables: Sequence[np.ndarray] | None, runs: int, reps: int = 1):
    """``run_batch``'s ``tables`` for controllers ``tables`` (one each, or one list of ``runs``
    per controller, or None) whose rows are repeated ``runs`` times each, the whole ``reps``
    times: None if no controller has a table."""
    if tables is None or not any(isinstance(t, list) or t.size for t in tables):
        return None
    return [r for t in tables for r in (t if isinstance(t, list) else [t] * runs)] * reps


def run_grid(samples: UncertaintySet, ctrls: Sequence[np.ndarray], plants: Sequence[str],
             sensors: Sensors, t_final: float = T_FINAL,
             tables: Sequence[np.ndarray] | None = None) -> np.ndarray:
    """Metrics of every (plant, controller, sample) combination in *one* batch call;
    ``tables`` are the controllers' tables (:meth:`StudyController.table`), if any.

    Returns an array of shape ``(len(plants), len(ctrls), len(samples), N_MET)``.
    """
    n, nc, nk = len(samples), len(ctrls), len(plants)
    pl = np.concatenate([np.repeat(samples.plants(k)[None], nc, axis=0).reshape(nc * n, -1)
                         for k in plants])
    cs = np.tile(np.repeat(np.stack(ctrls), n, axis=0), (nk, 1))
    reps = nk * nc
    met = run_batch(np.tile(samples.x0, (reps, 1)), pl, cs, sensors.pack(),
                    seeds=np.tile(samples.seeds, reps), rate=np.tile(samples.rate, reps),
                    t_final=t_final, substeps=np.tile(samples.substeps, reps),
                    tables=per_run_tables(tables, n, nk),
                    allow_long=True)  # the study's size is checked by its command
    return met.reshape(nk, nc, n, -1)


@dataclass
class StudyResult:
    """The robustness study's outcome.

    ``settings`` (plain JSON data); ``results``, one :func:`summarize` row (plus ``label``,
    ``controller``, ``gains``, ``plant``) per controller and plant; ``metrics[(label, plant)]``
    the raw ``run_batch`` rows; ``samples`` the :class:`UncertaintySet`; ``ofat`` the
    one-factor-at-a-time rows when they were run (:func:`run_ofat`).  Its figures:
    :func:`furuta.studies.robustness.report.plot_study`.
    """

    settings: dict
    results: list[dict]
    metrics: dict[tuple[str, str], np.ndarray]
    samples: UncertaintySet
    ofat: list[dict] | None = None
    bounds: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, key: str):
        """``study["results"]`` as ``study.results`` (the form of earlier versions)."""
        return getattr(self, key)

    def to_pandas(self):
        """One row per controller and plant: the summaries as a ``pandas.DataFrame``."""
        import pandas as pd  # pandas is slow to import: only here

        return pd.DataFrame(self.results)


def run_study(n_samples: int = 200, seed: int = 0, plants: Sequence[str] = ("paper", "rigid"),
              progress: bool = True,
              controllers: Sequence[StudyController] | None = None,
              t_final: float = T_FINAL, nominal: Params | None = None,
              design: Params | None = None, uncertainty: str = DEFAULT_UNCERTAINTY,
              bound: bool = False, bound_mesh: tuple[int, ...] | None = None) -> StudyResult:
    """Run the study: every controller on every sampled plant, both plant structures.

    ``nominal`` (default: the set's own preset, ``qube-servo-3-identified`` for the measured
    set and ``qube-servo-2`` for ``v1``) is the plant the uncertainty set is drawn around and
    the controllers are designed on, unless ``design`` names other parameters for the
    controllers (``--controller-preset``).  ``uncertainty`` names the set
    (:data:`UNCERTAINTY_SETS`, default :data:`DEFAULT_UNCERTAINTY`).  ``bound`` also solves
    each sample's time-optimal swing-up on each plant structure (``bound_mesh`` its meshes) and
    reports every swing-up time as a multiple of it (:mod:`furuta.studies.robustness.bound`).
    Returns a :class:`StudyResult`; :func:`furuta.studies.robustness.report.write_outputs`
    writes its markdown table, a JSON summary and PNG plots.
    """
    say = _sayer(progress)
    controllers = tuple(controllers or study_controllers())
    sample, centre, description = uncertainty_set(uncertainty, nominal)
    samples = sample(n_samples, seed)
    nominal = centre
    sensors = study_sensors()
    compiled = [sc for sc in controllers if not is_python(sc.name)]
    python = {sc.label: sc.build(design or nominal) for sc in controllers if is_python(sc.name)}
    for ctrl in python.values():  # each refuses the study's rates or sensors before any run
        check_stepped(ctrl, samples.rate, sensors)
    packed = [sc.pack(design or nominal) for sc in compiled]
    tables = [sc.tables(design or nominal, samples.rate, sensors) for sc in compiled]
    say(f"robustness: {len(samples)} samples x {len(controllers)} controllers x "
        f"{len(plants)} plants = {len(samples) * len(controllers) * len(plants)} runs "
        f"of {t_final:g} s")
    t0 = time.perf_counter()
    grid = run_grid(samples, packed, plants, sensors, t_final, tables) if compiled else None
    if compiled:
        say(f"  done in {time.perf_counter() - t0:.1f} s")
    stepped = {}  # the Python controllers' rows: every sample stepped from Python
    for sc in controllers:
        if is_python(sc.name):
            ctrl = python[sc.label]
            for kind in plants:
                tell = progress_lines(progress, f"{sc.label}, {kind} (stepped from Python)",
                                      len(samples), say)
                stepped[(sc.label, kind)] = run_stepped(ctrl, samples, kind, sensors, t_final,
                                                        tell)
    bounds = {}
    if bound:
        say(f"robustness: the time-optimal swing-up of each sample ({len(samples)} x "
            f"{len(plants)} problems, about 4 s each, cached)")
        bounds = {kind: sample_bounds(samples, kind, nominal, mesh=bound_mesh, say=say)
                  for kind in plants}
    results, metrics = [], {}
    for i, kind in enumerate(plants):
        for sc in controllers:
            met = (stepped[(sc.label, kind)] if is_python(sc.name)
                   else grid[i, compiled.index(sc)])
            row = {"label": sc.label, "controller": sc.name, "gains": sc.gains,
                   "model_changes": sc.model_changes,
                   "compensate_damping": sc.compensate_damping, "plant": kind,
                   **summarize(met, bounds=bounds.get(kind))}
            results.append(row)
            metrics[(sc.label, kind)] = met
            say(f"  {kind:5s} {sc.label:30s} success {row['success_rate']:6.1%} "
                f"({row['successes']}/{row['n']})")
    settings = {"n_samples": int(n_samples), "seed": int(seed), "plants": list(plants),
                "t_final": t_final, "hold": HOLD, "balance_tol": BALANCE_TOL,
                "arm_limit_deg": ARM_LIMIT_DEG, "rates": list(RATES),
                "nominal": NOMINAL_PRESET if nominal is None else nominal.as_dict(),
                **({} if design is None else {"controller_design": design.as_dict()}),
                "sensors": dict(sensors.__dict__), "uncertainty": description,
                "default_gains": dict(DEFAULT_GAINS),
                "uncertainty_set": uncertainty,
                **({"bounds": {k: [None if np.isnan(v) else float(v) for v in b]
                               for k, b in bounds.items()}} if bound else {})}
    return StudyResult(settings=settings, results=results, metrics=metrics, samples=samples,
                       bounds=bounds)


def _sayer(progress: bool) -> Callable[[str], None]:
    if not progress:
        return lambda _m: None
    return lambda m: print(m, file=sys.stderr, flush=True)


# ---- one factor at a time ---------------------------------------------------------------------
@dataclass(frozen=True)
class Factor:
    """One non-ideal effect applied alone to the ideal nominal plant."""

    label: str
    changes: dict = field(default_factory=dict)
    sensors: Sensors = IDEAL
    rate: float = DEFAULT_RATE
    scale: dict = field(default_factory=dict)  # parameter -> multiplicative factor


def ofat_factors() -> tuple[Factor, ...]:
    """The one-factor-at-a-time cases of the failure analysis (docs/robustness.md)."""
    quant = replace(IDEAL, counts=QUBE.counts)
    filt = replace(QUBE, counts=0)
    return (
        Factor("ideal nominal"),
        Factor("500 Hz", rate=500.0),
        Factor("Dp = 2e-5", {"Dp": 2e-5}),
        Factor("Dp = 5e-5", {"Dp": 5e-5}),
        Factor("Dp = 5e-4 (max)", {"Dp": 5e-4}),
        Factor("Dr = 1.5e-3 (max)", {"Dr": 1.5e-3}),
        Factor("Dr = 5e-6 (min)", {"Dr": 5e-6}),
        Factor("arm Coulomb 7.1e-4", {"tau_cr": 7.1e-4, "v_coulomb": V_COULOMB}),
        Factor("pendulum Coulomb 1.2e-5", {"tau_cp": 1.2e-5, "v_coulomb": V_COULOMB}),
        Factor("cable 2.4e-3", {"k_cable": 2.384e-3}),
        Factor("rotor+hub inertia", {"Jm": QS2_EFFECTS["Jm"]}),
        Factor("dead band 0.65 V", {"deadband": 0.65}),
        Factor("quantization 2048", sensors=quant),
        Factor("filter 50 rad/s", sensors=filt),
        Factor("quantization + filter", sensors=QUBE),
        Factor("delay 1 sample", sensors=Sensors(delay=1)),
        Factor("delay 5 samples", sensors=Sensors(delay=5)),
        Factor("Mp +10 %", scale={"Mp": 1.1}),
        Factor("Mp -10 %", scale={"Mp": 0.9}),
        Factor("Lp +10 %", scale={"Lp": 1.1}),
        Factor("Lp -10 %", scale={"Lp": 0.9}),
        Factor("Jr +10 %", scale={"Jr": 1.1}),
        Factor("kt, km -10 %", scale={"kt": 0.9, "km": 0.9}),
        Factor("Rm +10 %", scale={"Rm": 1.1}),
        Factor("realistic (all effects)", dict(QS2_EFFECTS), QUBE),
    )


def run_ofat(n_alpha: int = 24, plant: str = "paper",
             controllers: Sequence[StudyController] | None = None,
             factors: Sequence[Factor] | None = None, t_final: float = T_FINAL,
             progress: bool = True, nominal: Params | None = None,
             design: Params | None = None) -> list[dict]:
    """Success of each controller with one effect at a time, over ``n_alpha`` initial angles.

    Initial angles are the midpoints of ``n_alpha`` equal cells of ``+-0.3`` rad; the plant is
    the nominal preset with only the factor's change, the controller always the nominal one
    (or the one designed on ``design``).
    Returns one row per factor: ``{"factor", "n", label: successes, label + " time": median
    swing-up time of the successes}``.
    """
    say = _sayer(progress)
    controllers = tuple(controllers or study_controllers())
    factors = tuple(factors or ofat_factors())
    nominal = nominal or get_preset(NOMINAL_PRESET)
    packed = np.stack([sc.pack(design or nominal) for sc in controllers])
    a = ALPHA0_MAX * ((np.arange(n_alpha) + 0.5) * 2.0 / n_alpha - 1.0)
    nc, na = len(controllers), a.size
    x0 = np.zeros((nc * na, 4))
    x0[:, 1] = np.tile(a, nc)
    rows = []
    for f in factors:
        p = nominal.with_(**{k: getattr(nominal, k) * v for k, v in f.scale.items()},
                          **f.changes)
        sub = max(1, math.ceil(1.0 / (f.rate * RK4_STEP) - 1e-9))
        tables = [sc.table(design or nominal, rate=f.rate, sensors=f.sensors)
                  for sc in controllers]
        met = run_batch(x0, plant_array(p, plant), np.repeat(packed, na, axis=0),
                        f.sensors.pack(), rate=f.rate, t_final=t_final, substeps=sub,
                        tables=per_run_tables(tables, na),
                        allow_long=True).reshape(nc, na, -1)
        row = {"factor": f.label, "n": na}
        for j, sc in enumerate(controllers):
            okm = success_mask(met[j])
            row[sc.label] = int(okm.sum())
            row[sc.label + " time"] = (float(np.median(met[j][okm, M_CAUGHT])) if okm.any()
                                       else None)
        rows.append(row)
        say(f"  {f.label:28s} " + " ".join(f"{row[sc.label]:3d}" for sc in controllers))
    return rows


