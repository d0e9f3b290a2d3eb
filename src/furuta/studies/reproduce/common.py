"""Shared machinery of the reproduction: runs, figures, CSV files and tables.

Every experiment module (``fig2``, ``fig3``, ...) has two functions:

* ``compute(ctx) -> dict`` runs the simulations and computes the numbers (cheap: numba runs of
  about 10 ms each).  It must not write files.  Its ``"facts"`` entry holds the plain numbers
  that the claims table, the reference-value tests and the report quote.
* ``render(ctx, data)`` writes the figures (PNG and SVG), the CSV data behind them and any
  tables, registering each in ``ctx`` so that the report can collect them.

:class:`Context` caches the results of ``compute`` so that an experiment needed by another
(``claims`` needs all of them) runs once.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from furuta._io import atomic_write
from furuta.constants import DEFAULT_RATE
from furuta.control.feedback_linearization import controller_model
from furuta.control.registry import build_controller
from furuta.plant.dynamics import plant_array
from furuta.plant.params import Params, get_preset
from furuta.sim.fidelity import REALISM_OFF, apply_fidelity
from furuta.sim.result import Result
from furuta.sim.sensors import IDEAL, Sensors
from furuta.sim.single import simulate
from furuta.viz.plotting import shade_modes  # noqa: F401  (re-exported for the figure modules)

#: The paper's experiments start near the hanging position; we use alpha(0) = 0.1 rad.
X0 = (0.0, 0.1, 0.0, 0.0)
RATE = DEFAULT_RATE  # Hz, sample rate of every run (the QUBE runs QUARC at 1 kHz or 500 Hz)
HARDWARE = "qube-servo-2"  # preset for hardware-like runs (identified small damping)
ANALYSIS = "paper-undamped"  # preset where the paper's analysis assumes no damping
CSV_STRIDE = 5  # CSV files keep every 5th sample (200 Hz), plenty for 1.7 Hz swings


def columns(r: Result) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(theta, alpha, theta', alpha')`` of a run as contiguous arrays (copies).  numba compiles
    a function once per array layout, and a column of ``r.x`` is a strided view: passing the
    columns contiguous lets the energy functions of ``section4`` and ``fig6_8`` share one
    compilation with the grids and the other contiguous arrays they are called with."""
    return tuple(np.ascontiguousarray(r.x[:, i]) for i in range(4))


def sign_corrected(kappa: float) -> float:
    """The sign-corrected gain: kappa -> -kappa (the sign that pumps energy on eq. 1)."""
    return -kappa


@dataclass(frozen=True)
class Run:
    """One closed-loop run of the reproduction, described by value (hashable, cacheable)."""

    controller: str  # registry name: tecs, tecs+lqr, astrom+lqr, ...
    gains: tuple[tuple[str, float], ...] = ()
    preset: str = HARDWARE
    changes: tuple[tuple[str, float], ...] = ()  # parameter overrides on the preset
    plant: str = "paper"
    x0: tuple[float, float, float, float] = X0
    t_final: float = 15.0
    rate: float = RATE
    hardware: bool = True  # apply the --fidelity option (hardware-like runs only)

    @property
    def gain_dict(self) -> dict[str, float]:
        return dict(self.gains)


def run(controller: str, *, preset: str = HARDWARE, plant: str = "paper", x0=X0,
        t_final: float = 15.0, rate: float = RATE, changes: dict | None = None,
        hardware: bool | None = None, **gains) -> Run:
    """Shorthand constructor of a :class:`Run` (keyword gains as in ``registry.DEFAULT_GAINS``)."""
    return Run(controller=controller, gains=tuple(sorted(gains.items())), preset=preset,
               changes=tuple(sorted((changes or {}).items())), plant=plant,
               x0=tuple(float(v) for v in x0), t_final=float(t_final), rate=float(rate),
               hardware=(preset == HARDWARE) if hardware is None else hardware)


@dataclass
class FigureRecord:
    stem: str
    title: str
    caption: str
    experiment: str


@dataclass
class Table:
    """A small table kept as rows of strings, rendered to Markdown and HTML."""

    name: str
    title: str
    header: list[str]
    rows: list[list[str]]
    note: str = ""

    def markdown(self) -> str:
        def esc(s: str) -> str:
            return str(s).replace("|", "\\|").replace("\n", " ")

        lines = ["| " + " | ".join(esc(h) for h in self.header) + " |",
                 "|" + "|".join("---" for _ in self.header) + "|"]
        lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in self.rows]
        return "\n".join(lines)

    def text(self) -> str:
        """Fixed-width rendering for the terminal."""
        cols = [self.header] + self.rows
        widths = [max(len(str(r[i])) for r in cols) for i in range(len(self.header))]
        out = ["  ".join(str(h).ljust(w) for h, w in zip(self.header, widths, strict=True))]
        out.append("  ".join("-" * w for w in widths))
        out += ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True))
                for r in self.rows]
        return "\n".join(out)


@dataclass
class Context:
    """State of one ``furuta reproduce`` invocation."""

    out: Path
    plant: str = "paper"
    fidelity: str = "ideal"
    quick: bool = False  # lower resolution, no SVG, short animation (tests)
    #: parameters of the hardware-like runs in place of the qube-servo-2 preset (--preset-file)
    hardware_params: Params | None = None
    say: Callable[[str], None] = print
    data: dict[str, dict] = field(default_factory=dict)
    rendered: set[str] = field(default_factory=set)
    figures: list[FigureRecord] = field(default_factory=list)
    tables: dict[str, Table] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    extras: dict[str, str] = field(default_factory=dict)  # e.g. animation file name
    timings: dict[str, float] = field(default_factory=dict)
    _runs: dict[Run, Result] = field(default_factory=dict)
    _controllers: dict[tuple, object] = field(default_factory=dict)

    # -- parameters and runs ------------------------------------------------------------------
    def params(self, r: Run) -> tuple[Params, Params, Sensors]:
        """(simulated plant parameters, controller's nominal parameters, sensors) of a run."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            base = (self.hardware_params if r.hardware and self.hardware_params is not None
                    else get_preset(r.preset))
            nominal = base.with_(**dict(r.changes))
        if r.hardware:
            # a preset file's own hardware terms win over the fidelity's defaults
            own = ({k: getattr(nominal, k) for k in REALISM_OFF}
                   if self.hardware_params is not None else {})
            params, sensors = apply_fidelity(nominal, self.fidelity, **own)
        else:
            params, sensors = nominal, IDEAL
        return params, nominal, sensors

    def simulate(self, r: Run) -> Result:
        """Simulate (once) and return the :class:`~furuta.sim.result.Result` of ``r``."""
        if r in self._runs:
            return self._runs[r]
        params, nominal, sensors = self.params(r)
        pm = controller_model(plant_array(nominal, "paper"))
        key = (r.controller, r.gains, r.preset, r.changes)  # an LQR design costs ~30 ms
        if key not in self._controllers:
            self._controllers[key] = build_controller(r.controller, pm, **r.gain_dict)
        ctrl = self._controllers[key]
        res = simulate(params=params, plant=r.plant, controller=ctrl, controller_params=nominal,
                       x0=r.x0, t_final=r.t_final, rate=r.rate, sensors=sensors)
        res.settings["controller_name"] = r.controller
        self._runs[r] = res
        return res

    def model(self, preset: str = ANALYSIS, changes: dict | None = None) -> np.ndarray:
        """The controller's nominal model array for a preset (eq. 2 knows no damping)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            p = get_preset(preset).with_(**(changes or {}))
        return controller_model(plant_array(p, "paper"))

    def get(self, name: str) -> dict:
        """The computed data of experiment ``name`` (computing it on first use)."""
        from furuta.studies.reproduce import EXPERIMENTS  # the registry imports this module

        if name not in self.data:
            t0 = time.perf_counter()
            self.data[name] = EXPERIMENTS[name].module().compute(self)
            self.timings[name] = self.timings.get(name, 0.0) + time.perf_counter() - t0
        return self.data[name]

    # -- output ---------------------------------------------------------------------------------
    def path(self, name: str) -> Path:
        return self.out / name

    def write_bytes(self, name: str, data: bytes) -> None:
        """Write a file of the output folder atomically, with the usual mode."""
        path = self.path(name)
        atomic_write(path, data)
        self.files.append(name)

    def write_text(self, name: str, text: str) -> None:
        self.write_bytes(name, text.encode())

    def save_figure(self, fig, stem: str, title: str, caption: str, experiment: str) -> None:
        """Write ``stem.png`` and ``stem.svg`` (not in quick mode) and register the figure."""
        import matplotlib  # only when a figure is saved (slow import)

        formats = ("png",) if self.quick else ("png", "svg")
        with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": "furuta"}):
            for fmt in formats:
                buf = io.BytesIO()
                fig.savefig(buf, format=fmt, dpi=60 if self.quick else 100,
                            metadata={"Date": None} if fmt == "svg" else None)
                self.write_bytes(f"{stem}.{fmt}", buf.getvalue())
                # keep the constrained layout computed for the first format (layout is the
                # most expensive part of saving)
                fig.set_layout_engine("none")
        self.figures.append(FigureRecord(stem, title, caption, experiment))

    def save_csv(self, stem: str, header: Sequence[str], rows) -> None:
        """Write ``stem.csv`` (numbers with 7 significant digits)."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(list(header))
        for row in rows:
            w.writerow([_fmt_cell(v) for v in row])
        self.write_bytes(f"{stem}.csv", buf.getvalue().encode())

    def save_runs_csv(self, stem: str, runs: dict[str, Result]) -> None:
        """Long-format CSV of several runs: ``run, t, theta, alpha, theta_dot, alpha_dot,
        voltage, mode``, every ``CSV_STRIDE`` samples (vectorised formatting)."""
        names = ["run", "t", "theta", "alpha", "theta_dot", "alpha_dot", "voltage", "mode"]
        buf = io.StringIO()
        buf.write(",".join(names) + "\n")
        for label, res in runs.items():
            k = slice(None, None, CSV_STRIDE)
            arr = np.column_stack([res.t[k], res.x[k], res.voltage[k], res.mode[k]])
            quoted = '"' + label.replace('"', '""') + '"' if ("," in label or '"' in label) \
                else label
            fmt = quoted.replace("%", "%%") + "," + ",".join(["%.7g"] * 6) + ",%d"
            np.savetxt(buf, arr, fmt=fmt, delimiter=",")
        self.write_bytes(f"{stem}.csv", buf.getvalue().encode())

    def add_table(self, table: Table) -> None:
        self.tables[table.name] = table


def _fmt_cell(v) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, bool | np.bool_):
        return str(bool(v))
    if isinstance(v, int | np.integer):
        return str(int(v))
    v = float(v)
    if not math.isfinite(v):
        return "" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return f"{v:.7g}"


# ---- plotting helpers -------------------------------------------------------------------------
def figure(nrows: int, ncols: int, width: float, height: float, **kw):
    """A matplotlib Figure (no pyplot, no GUI backend) and its axes grid."""
    from matplotlib.figure import Figure  # only when a figure is made (slow import)

    fig = Figure(figsize=(width, height), layout="constrained")
    axs = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axs


def gains_label(kappa: float, k_theta: float) -> str:
    return f"κ = {kappa:+g}, kθ = {k_theta:g}"


def column_titles(kappa: float) -> tuple[str, str]:
    """Titles of the 'as printed' and 'sign-corrected' columns for a printed kappa."""
    return (f"as printed: κ = {kappa:+g}", f"sign-corrected: κ = {sign_corrected(kappa):+g}")


def plot_stride(n: int, target: int = 4000) -> int:
    """Every how many samples to plot so a line has about ``target`` points."""
    return max(1, n // target)


def envelope(t: np.ndarray, y: np.ndarray, window: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Centres and ``max |y|`` of consecutive windows of ``window`` seconds."""
    edges = np.arange(t[0], t[-1] + 1e-12, window)
    centres, peaks = [], []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        k = (t >= a) & (t < b)
        if k.any():
            centres.append(0.5 * (a + b))
            peaks.append(float(np.max(np.abs(y[k]))))
    return np.array(centres), np.array(peaks)


def window_max(res: Result, col: int, t0: float, t1: float) -> float:
    k = (res.t >= t0) & (res.t <= t1)
    return float(np.max(np.abs(res.x[k, col])))


def mirror_to_positive(res: Result) -> tuple[np.ndarray, bool]:
    """States mirrored by the symmetry (theta, alpha, V) -> -(theta, alpha, V) of eq. (1) when
    the pendulum goes up on the negative side, so that upright is at +pi as in the paper."""
    k = res.metrics.get("caught_at")
    if k is None:
        return res.x, False
    i = int(np.searchsorted(res.t, k))
    if res.x[min(i, len(res.t) - 1), 1] < 0:
        return -res.x, True
    return res.x, False


def fmt(v, digits: int = 3) -> str:
    """Compact number formatting for tables (None -> '-')."""
    if v is None:
        return "–"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    v = float(v)
    if not math.isfinite(v):
        return "–"
    return f"{v:.{digits}g}"


def ensure_dir(path: Path) -> None:
    os.makedirs(path, exist_ok=True)
