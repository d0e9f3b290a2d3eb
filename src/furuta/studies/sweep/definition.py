"""What a sweep is: the sweepable names and their kinds, the grid and sample dimensions, and the
typed, frozen :class:`SweepDefinition` with its JSON form and hash.

The JSON form is the on-disk ``sweep.json`` (``DIR/sweep.json`` holds ``{"definition": ...,
"hash": ...}``), the Parquet metadata ``furuta_sweep`` and what a Dask worker receives; its keys,
their order and the hash (:func:`definition_hash`, the first 16 hex digits of the SHA-256 of the
canonical JSON) are a file format: a folder written by an earlier version resumes only if they
stay the same (``tests/test_sweep.py`` checks them against bytes written by the original code).
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import json
import math
from dataclasses import dataclass

import numpy as np

from furuta import __version__
from furuta._inputs import InputError, loads_json
from furuta.constants import DEFAULT_RATE
from furuta.control.registry import CONTROLLERS, DEFAULT_GAINS, is_python, planned
from furuta.plant.dynamics import PLANTS
from furuta.plant.params import FIELDS, ParameterError, preset_digest
from furuta.sim.sensors import Sensors

# ---- what can be swept ---------------------------------------------------------------------------
#: controller gains, in the units of :data:`furuta.control.registry.DEFAULT_GAINS` (arm_limit in
#: rad)
GAIN_NAMES: tuple[str, ...] = tuple(DEFAULT_GAINS)
#: the controller's model: ``fl_dp`` is ``--fl-dp`` (the pendulum damping its linearization
#: cancels); swept like a gain, each value designs the controller (and its LQR) on that model
MODEL_NAMES: tuple[str, ...] = ("fl_dp",)
#: the plan of ``traj+lqr`` (docs/tracking.md): ``margin`` is ``--margin``, the share of the
#: voltage limit the swing-up is planned at; each value is a plan of its own
PLAN_NAMES: tuple[str, ...] = ("margin",)
#: the controller planned before the run
TRAJ_LQR = "traj+lqr"
#: initial state components, x0 = [theta0, alpha0, theta_dot0, alpha_dot0]
X0_NAMES: tuple[str, ...] = ("theta0", "alpha0", "theta_dot0", "alpha_dot0")
#: plant parameters (the plant changes, the controller keeps the nominal model)
PLANT_NAMES: tuple[str, ...] = FIELDS
#: ``mc_<param>``: relative deviation of a plant parameter in percent of its base value
MC_PREFIX = "mc_"
#: sensor and actuator settings (:class:`furuta.sim.sensors.Sensors` fields); ``counts`` and
#: ``delay`` take whole numbers, ``filter`` 0 or 1 (another value is refused, not read as on)
SENSOR_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Sensors))
SENSOR_INTEGERS = ("counts", "delay", "filter")
#: parameters perturbed by ``--mc PCT``
MC_DEFAULT: tuple[str, ...] = ("Mp", "Lp", "Lr", "Jp", "Jr", "Rm", "kt", "km", "Dr", "Dp")

FORMAT = 1
MAX_DIMS = 255  # stream numbers 1..255 of the per-run random keys
#: the most runs of one sweep, even with --yes: the run indices, the per-run keys and the grid
#: values stay exact and in memory (docs/cli.md)
MAX_RUNS = 10**8
#: the most runs of one chunk (its input arrays are about 1.5 kB a run)
MAX_CHUNK = 2**20
#: seeds are 64-bit
SEED_MAX = 2**64 - 1
#: grids longer than this are validated without building their whole value array
_LONG_GRID = 10**6


class SweepError(ValueError):
    """A sweep definition or its output folder is not acceptable."""


def kind_of(name: str) -> str:
    """``"gain"``, ``"x0"``, ``"plant"``, ``"sensor"``, ``"mc"`` or ``"rate"``; unknown names
    raise."""
    if name in GAIN_NAMES or name in MODEL_NAMES or name in PLAN_NAMES:
        return "gain"
    if name in X0_NAMES:
        return "x0"
    if name in PLANT_NAMES:
        return "plant"
    if name in SENSOR_NAMES:
        return "sensor"
    if name == "rate":
        return "rate"
    if name.startswith(MC_PREFIX) and name[len(MC_PREFIX):] in PLANT_NAMES:
        return "mc"
    known = [*GAIN_NAMES, *MODEL_NAMES, *PLAN_NAMES, *X0_NAMES, *PLANT_NAMES, *SENSOR_NAMES, "rate",
             *(MC_PREFIX + p for p in PLANT_NAMES)]
    near = difflib.get_close_matches(name, known, n=1)
    hint = f" (did you mean {near[0]}?)" if near else ""
    raise SweepError(
        f"unknown sweep parameter {name!r}{hint}; sweepable: gains {', '.join(GAIN_NAMES)}, "
        f"{', '.join(MODEL_NAMES)}; {', '.join(PLAN_NAMES)} ({TRAJ_LQR}); "
        f"initial state {', '.join(X0_NAMES)}; any plant parameter ({', '.join(PLANT_NAMES)}); "
        f"sensors ({', '.join(SENSOR_NAMES)}); rate; mc_<plant parameter> (percent)")


def plant_field(name: str) -> str:
    """The plant parameter that a ``plant`` or ``mc`` dimension changes."""
    return name[len(MC_PREFIX):] if name.startswith(MC_PREFIX) else name


def sensor_value(name: str, v: float):
    """A swept number as the :class:`~furuta.sim.sensors.Sensors` field ``name`` takes it."""
    if name not in SENSOR_INTEGERS:
        return float(v)
    if not float(v).is_integer():
        raise SweepError(f"{name}={v:g}: {name} takes whole numbers")
    if name == "filter":
        if v not in (0, 1):
            raise SweepError(f"{name}={v:g}: {name} is off or on, 0 or 1")
        return bool(v)
    return int(v)


# ---- dimensions ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class GridDim:
    """``N`` evenly spaced values from ``start`` to ``stop`` inclusive (N = 1: ``start``)."""

    name: str
    start: float
    stop: float
    n: int

    def values(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.n)

    def extremes(self, limit: int = 101) -> list[float]:
        """The values to validate: at most ``limit`` of the grid's values, ends included (the
        values :meth:`values` holds, computed without building it for a long grid)."""
        idx = np.unique(np.linspace(0, self.n - 1, min(self.n, limit)).round().astype(np.int64))
        if self.n <= _LONG_GRID:
            return self.values()[idx].tolist()
        step = (self.stop - self.start) / (self.n - 1)  # numpy.linspace's own arithmetic
        v = idx * step + self.start
        v[-1] = self.stop
        return v.tolist()


@dataclass(frozen=True)
class SampleDim:
    """Uniform random values in ``[low, high)``."""

    name: str
    low: float
    high: float

    def extremes(self) -> list[float]:
        """The values to validate: the bounds (the constraints on plant parameters are
        intervals)."""
        return [self.low, self.high]


def _finite(text: str, what: str, spec: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise SweepError(f"{what} {text!r} in {spec!r} is not a number") from None
    if not math.isfinite(v):
        raise SweepError(f"{what} in {spec!r} must be finite")
    return v


def _split(spec: str, parts: int, form: str) -> tuple[str, list[str]]:
    name, eq, rng = spec.partition("=")
    name = name.strip()
    fields = rng.split(":")
    if not eq or not name or len(fields) != parts or any(not f.strip() for f in fields):
        raise SweepError(f"expected {form}, got {spec!r}")
    kind_of(name)
    return name, [f.strip() for f in fields]


def parse_grid(spec: str) -> GridDim:
    """``NAME=START:STOP:N`` -> :class:`GridDim` (N a whole number >= 1)."""
    name, (a, b, n) = _split(spec, 3, "NAME=START:STOP:N")
    start, stop = _finite(a, "START", spec), _finite(b, "STOP", spec)
    try:
        count = int(n)
    except ValueError:
        raise SweepError(f"N {n!r} in {spec!r} is not a whole number") from None
    if count <= 0:
        raise SweepError(f"N must be >= 1 in {spec!r}")
    if count > MAX_RUNS:
        raise SweepError(f"N must be <= {MAX_RUNS:,} (the most runs of a sweep) in {spec!r}")
    if not math.isfinite(stop - start):
        raise SweepError(f"STOP - START must be finite in {spec!r}")
    return GridDim(name, start, stop, count)


def parse_sample(spec: str) -> SampleDim:
    """``NAME=LOW:HIGH`` -> :class:`SampleDim` (LOW < HIGH)."""
    name, (a, b) = _split(spec, 2, "NAME=LOW:HIGH")
    low, high = _finite(a, "LOW", spec), _finite(b, "HIGH", spec)
    if not low < high:
        raise SweepError(f"LOW must be < HIGH in {spec!r}")
    if not math.isfinite(high - low):
        raise SweepError(f"HIGH - LOW must be finite in {spec!r}")
    return SampleDim(name, low, high)


# ---- the definition ------------------------------------------------------------------------------
def canonical(obj) -> str:
    """Sorted, compact JSON: the form that is hashed."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"))


def definition_hash(obj: dict) -> str:
    """First 16 hex digits of the SHA-256 of the canonical JSON of a definition's dict."""
    return hashlib.sha256(canonical(obj).encode()).hexdigest()[:16]


def auto_chunk_size(runs: int, steps_per_run: float) -> int:
    """About 5e6 RK4 steps per chunk (a power of two, 16..4096), and at least ~8 chunks."""
    target = 2 ** round(math.log2(max(5e6 / max(steps_per_run, 1.0), 1.0)))
    return int(max(1, min(target, 4096, max(16, -(-runs // 8)))))


def _frozen(v):
    """Lists (JSON) and tuples as tuples, so that a definition is hashable."""
    return tuple(v) if isinstance(v, (list, tuple)) else v


@dataclass(frozen=True, kw_only=True, eq=False)
class SweepDefinition:
    """Everything that determines the runs of a sweep (and so its table); frozen and hashable.

    ``gains`` holds ``(key, value)`` pairs in the order given (the order is kept in
    ``sweep.json``; the hash does not depend on it), ``lqr_q`` among them as a 4-tuple.
    Two definitions are equal when their canonical JSON is (the same sweep, whatever the
    order of the gains).  ``controller_preset`` (``--controller-preset``) names the parameters
    the controller is designed on when they are not the plant's (None: ``preset`` with
    ``sets``).  A preset file (``file:PATH``) enters by content as well as by path:
    ``preset_digest`` and ``controller_preset_digest`` are the digests of its values
    (:func:`furuta.plant.params.preset_digest`, computed when not given), so that a sweep is
    resumed only on the same values and a worker refuses a file that has changed.
    ``margin`` is ``--margin`` of ``traj+lqr`` (None: its default; refused with another
    controller).  ``chunk_size=None`` picks :func:`auto_chunk_size`.  Build one with
    :func:`furuta.studies.sweep.make_definition` (which also checks every value against the
    plant, the controller and the sensors), or read one with :meth:`from_json`.
    """

    controller: str = "tecs+lqr"
    plant: str = "paper"
    preset: str = "qube-servo-2"
    sets: tuple[tuple[str, float], ...] = ()
    fidelity: str = "ideal"
    rate: float = DEFAULT_RATE
    substeps: int = 1
    controller_plant: str = "paper"
    compensate_damping: bool = False
    gains: tuple[tuple[str, float | tuple[float, ...]], ...] = ()
    x0: tuple[float, float, float, float] = (0.0, 0.1, 0.0, 0.0)
    t_final: float = 10.0
    grid: tuple[GridDim, ...] = ()
    sample: tuple[SampleDim, ...] = ()
    samples: int = 1
    seed: int = 0
    mc: float | None = None
    fl_dp: float | None = None
    controller_preset: str | None = None
    margin: float | None = None
    chunk_size: int | None = None
    preset_digest: str | None = None
    controller_preset_digest: str | None = None
    format: int = FORMAT
    furuta_version: str = __version__

    def __post_init__(self) -> None:
        put = object.__setattr__
        gains = self.gains.items() if isinstance(self.gains, dict) else self.gains
        put(self, "gains", tuple((k, _frozen(v)) for k, v in gains))
        put(self, "sets", tuple((k, v) for k, v in self.sets))
        put(self, "x0", tuple(self.x0))
        put(self, "grid", tuple(self.grid))
        put(self, "sample", tuple(self.sample))
        for field, name in (("preset_digest", self.preset),
                            ("controller_preset_digest", self.controller_preset)):
            if getattr(self, field) is None and name is not None:
                try:  # a preset file by content (docs/sweeps.md): its values' digest
                    put(self, field, preset_digest(name))
                except ParameterError:
                    pass  # an unreadable file is refused where its values are read
        self._check()
        if self.chunk_size is None:
            put(self, "chunk_size", auto_chunk_size(self.n_runs, self.t_final * self.max_rate))
        put(self, "_canonical", canonical(self.to_dict()))

    def __eq__(self, other) -> bool:
        if not isinstance(other, SweepDefinition):
            return NotImplemented
        return self._canonical == other._canonical

    def __hash__(self) -> int:
        return hash(self._canonical)

    def _check(self) -> None:
        if self.format != FORMAT:
            raise SweepError(f"sweep definition format {self.format} is not {FORMAT}")
        if self.controller not in CONTROLLERS:
            raise SweepError(f"unknown controller {self.controller!r}; choose from "
                             f"{', '.join(CONTROLLERS)}")
        if is_python(self.controller):
            raise SweepError(f"{self.controller} is a Python controller, and a sweep runs in the "
                             "compiled batch engine, which cannot call Python: run it with "
                             "furuta simulate or furuta robustness --controller")
        self._check_plan()
        for what, kind in (("--plant", self.plant), ("--controller-plant",
                                                     self.controller_plant)):
            if kind not in PLANTS:
                raise SweepError(f"unknown {what} {kind!r}; choose from {', '.join(PLANTS)}")
        if not (math.isfinite(self.t_final) and self.t_final > 0):
            raise SweepError("--t-final must be > 0")
        if not 0 <= int(self.seed) <= SEED_MAX:
            raise SweepError(f"--seed must be in [0, 2**64 - 1], got {self.seed}")
        if self.mc is not None and not 0 < self.mc < 100:
            raise SweepError(f"--mc must be a percentage in (0, 100), got {self.mc:g}")
        if self.samples < 1:
            raise SweepError("--samples must be >= 1")
        if len(self.x0) != 4:
            raise SweepError("x0 must have 4 components")
        names = [d.name for d in self.dims]
        fields_used: dict[str, str] = {}
        for nm in names:
            if names.count(nm) > 1:
                raise SweepError(f"{nm} is swept twice")
            if kind_of(nm) in ("plant", "mc"):
                field = plant_field(nm)
                if field in fields_used:
                    raise SweepError(f"{field} is swept twice (as {fields_used[field]} and "
                                     f"{nm})")
                fields_used[field] = nm
        if len(names) > MAX_DIMS:
            raise SweepError(f"at most {MAX_DIMS} swept parameters")
        for d in self.grid:
            if int(d.n) != d.n or d.n < 1:
                raise SweepError(f"{d.name}: a grid has a whole number >= 1 of values")
        if self.n_runs > MAX_RUNS:
            shape = " x ".join(f"{n:,}" for n in self.grid_shape[:16]) or "1"
            shape += " x ..." if len(self.grid) > 16 else ""
            runs = (f"{self.n_runs:,}" if self.n_runs < 10**24
                    else f"about 10^{int(self.n_runs.bit_length() * math.log10(2))}")
            raise SweepError(f"this sweep has {runs} runs ({shape} grid points x "
                             f"{self.samples:,} samples); a sweep has at most {MAX_RUNS:,}")
        if self.chunk_size is not None and not 1 <= self.chunk_size <= MAX_CHUNK:
            raise SweepError(f"--chunk-size must be in [1, {MAX_CHUNK:,}], got "
                             f"{self.chunk_size}")

    def _check_plan(self) -> None:
        """``margin`` (given or swept) only with ``traj+lqr``, in (0, 1]; ``traj+lqr`` with no
        gain, no ``fl_dp`` and its model on eq. (1) (its gains are its plan's)."""
        swept = {d.name for d in self.dims}
        if not planned(self.controller):
            if self.margin is not None or "margin" in swept:
                raise SweepError(f"margin (--margin) is an option of --controller {TRAJ_LQR}: "
                                 "give that controller, or leave it out")
            return
        if self.margin is not None and not (math.isfinite(self.margin)
                                            and 0.0 < self.margin <= 1.0):
            raise SweepError(f"--margin must be in (0, 1] (a share of the voltage limit), got "
                             f"{self.margin:g}")
        ignored = [k for k, _ in self.gains] + sorted(
            n for n in swept if kind_of(n) == "gain" and n not in PLAN_NAMES)
        ignored += ["fl_dp"] * (self.fl_dp is not None)
        ignored += ["compensate_damping"] * self.compensate_damping
        ignored += ["controller_plant"] * (self.controller_plant != "paper")
        if ignored:
            raise SweepError(f"{ignored[0]} has no effect on --controller {self.controller} "
                             "(its gains are its plan's): leave it out; margin is its one "
                             "option")

    # -- derived sizes -------------------------------------------------------------------------
    @property
    def dims(self) -> tuple[GridDim | SampleDim, ...]:
        """Grid dimensions, then sample dimensions."""
        return (*self.grid, *self.sample)

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(d.n for d in self.grid)

    @property
    def n_grid(self) -> int:
        """Grid points, an exact integer (a product of int64 would wrap around)."""
        return math.prod(int(n) for n in self.grid_shape)

    @property
    def n_runs(self) -> int:
        return self.n_grid * self.samples

    @property
    def n_chunks(self) -> int:
        return -(-self.n_runs // self.chunk_size)

    def chunk_range(self, k: int) -> tuple[int, int]:
        """Runs ``first .. stop-1`` of chunk ``k``."""
        cs = self.chunk_size
        return k * cs, min((k + 1) * cs, self.n_runs)

    @property
    def max_rate(self) -> float:
        for d in self.grid:
            if d.name == "rate":
                return max(d.start, d.stop)
        for s in self.sample:
            if s.name == "rate":
                return s.high
        return self.rate

    def gain_map(self) -> dict:
        """The gains as a dict (``lqr_q`` a tuple)."""
        return dict(self.gains)

    # -- JSON ----------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """Plain JSON data, keys in the order of ``sweep.json`` (``fl_dp``,
        ``controller_preset``, ``margin`` and the digests of preset files only when given, so
        that the hash of every other sweep is what earlier versions wrote)."""
        d = {"format": self.format, "furuta_version": self.furuta_version,
             "controller": self.controller, "plant": self.plant, "preset": self.preset,
             "sets": [[k, v] for k, v in self.sets], "fidelity": self.fidelity,
             "rate": self.rate, "substeps": self.substeps,
             "controller_plant": self.controller_plant,
             "compensate_damping": self.compensate_damping,
             "gains": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.gains},
             "x0": list(self.x0), "t_final": self.t_final,
             "grid": [dataclasses.asdict(g) for g in self.grid],
             "sample": [dataclasses.asdict(s) for s in self.sample],
             "samples": self.samples, "seed": self.seed, "mc": self.mc}
        if self.fl_dp is not None:
            d["fl_dp"] = self.fl_dp
        if self.controller_preset is not None:
            d["controller_preset"] = self.controller_preset
        if self.margin is not None:
            d["margin"] = self.margin
        for key in ("preset_digest", "controller_preset_digest"):  # preset files only
            if getattr(self, key) is not None:
                d[key] = getattr(self, key)
        d["chunk_size"] = self.chunk_size
        d["n_runs"] = self.n_runs
        return d

    def to_json(self) -> str:
        """The canonical JSON (sorted keys, compact): what is hashed and sent to workers."""
        return self._canonical

    @property
    def hash(self) -> str:
        """First 16 hex digits of the SHA-256 of :meth:`to_json` (:func:`definition_hash`)."""
        return hashlib.sha256(self._canonical.encode()).hexdigest()[:16]

    @classmethod
    def from_dict(cls, d: dict) -> SweepDefinition:
        """The definition of :meth:`to_dict` data (``sweep.json``'s ``definition``)."""
        d = dict(d)
        n_runs = d.pop("n_runs", None)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise SweepError(f"unknown key {unknown[0]!r} in a sweep definition")
        try:
            grid = tuple(GridDim(**g) for g in d.pop("grid", ()))
            sample = tuple(SampleDim(**s) for s in d.pop("sample", ()))
            defn = cls(grid=grid, sample=sample, **d)
        except TypeError as exc:
            raise SweepError(f"not a sweep definition: {exc}") from None
        if n_runs is not None and n_runs != defn.n_runs:
            raise SweepError(f"the sweep definition says {n_runs} runs but defines "
                             f"{defn.n_runs}")
        return defn

    @classmethod
    def from_json(cls, text: str | bytes) -> SweepDefinition:
        try:  # decoded without internal errors (furuta._inputs)
            d = loads_json(text, "the sweep definition", constants=True)
        except InputError as exc:
            raise SweepError(str(exc)) from None
        if not isinstance(d, dict):
            raise SweepError("the sweep definition is not a JSON object")
        return cls.from_dict(d)
