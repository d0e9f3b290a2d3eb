"""Reproduction of Rodríguez-Cortés (Kybernetika 2018) in simulation: ``furuta reproduce``.

One module per figure or study, collected in :data:`EXPERIMENTS` (the order of a full run):

========== ==========================================================================
fig2       Fig. 2: kappa = 0, k_theta = 49.5 -- does the oscillation vanish? (damping)
fig3       Fig. 3: kappa = 1.15, k_theta = 0 -- phase plane and arm angle
fig4_5     Figs. 4-5: kappa = 1.15, k_theta = 49.5 -- phase plane, arm angle, voltage
fig6_8     Figs. 6-8: kappa = 1.5, k_theta = 49.5 with LQR -- swing-up, balance, H~e
section3   Sec. 3: general TECS law on fully actuated examples, eqs. (15)-(16)
section4   Sec. 4: V_a, H_a level sets, energy flow and the sign of kappa, zero sets
section5   Sec. 5: closed-form kappa = 0 solution, printed vs corrected vs simulation
comparison TECS (printed, corrected, best grid gains) vs Åström-Furuta and Quanser
animation  the swing-up of Figs. 6-8 as an MP4 or GIF (furuta.viz.animation)
claims     claims table (claims.md) and errata table
report     report.html: one self-contained page with all of the above
========== ==========================================================================

Every module has ``compute(ctx) -> dict`` (numbers, no files) and ``render(ctx, data)``
(figures, CSV, tables); see :mod:`furuta.studies.reproduce.common`.  Use :func:`reproduce` from
Python or ``furuta reproduce`` from the shell.
"""

from __future__ import annotations

import importlib
import os
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

from furuta._compiling import compilation_notices
from furuta.studies.reproduce.common import Context, ensure_dir


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    module_name: str

    def module(self):
        return importlib.import_module(f"furuta.studies.reproduce.{self.module_name}")


EXPERIMENTS: dict[str, Experiment] = {e.name: e for e in (
    Experiment("fig2", "Fig. 2: κ = 0, kθ = 49.5 (does the oscillation vanish?)", "fig2"),
    Experiment("fig3", "Fig. 3: κ = 1.15, kθ = 0 (phase plane, arm angle)", "fig3"),
    Experiment("fig4_5", "Figs. 4-5: κ = 1.15, kθ = 49.5 (phase plane, θ, V_m)", "fig4_5"),
    Experiment("fig6_8", "Figs. 6-8: κ = 1.5, kθ = 49.5 + LQR (swing-up and balance)", "fig6_8"),
    Experiment("section3", "Sec. 3: general TECS, equilibrium and stability (15)-(16)",
               "section3"),
    Experiment("section4", "Sec. 4: V_a, H_a, energy flow and the sign of κ, zero sets",
               "section4"),
    Experiment("section5", "Sec. 5: closed-form κ = 0 solution vs simulation", "section5"),
    Experiment("comparison", "Comparison: TECS vs Åström-Furuta vs Quanser", "comparison"),
    Experiment("animation", "Animation of the swing-up (MP4; GIF without ffmpeg)", "movie"),
    Experiment("claims", "Claims and errata tables", "claims"),
    Experiment("report", "Self-contained report.html", "report"),
)}


class ReproduceError(ValueError):
    """A bad experiment name or output folder."""


def select(only: Sequence[str] | None) -> list[str]:
    """Experiment names to run, in registry order; ``only`` may hold comma-separated names."""
    if not only:
        return list(EXPERIMENTS)
    names = [n.strip() for item in only for n in item.split(",") if n.strip()]
    bad = [n for n in names if n not in EXPERIMENTS]
    if bad or not names:
        raise ReproduceError(f"unknown experiment {bad[0] if bad else '(none)'!r}; choose from "
                             f"{', '.join(EXPERIMENTS)}")
    return [n for n in EXPERIMENTS if n in names]


def render(ctx: Context, name: str) -> None:
    """Compute (if needed) and write the outputs of experiment ``name`` once."""
    if name in ctx.rendered:
        return
    data = ctx.get(name)
    t0 = time.perf_counter()
    EXPERIMENTS[name].module().render(ctx, data)
    ctx.timings[name] = ctx.timings.get(name, 0.0) + time.perf_counter() - t0
    ctx.rendered.add(name)


def run_one(ctx: Context, name: str, i: int, total: int) -> None:
    """Experiment ``name``, the ``i``-th of ``total``, with its two progress lines."""
    t0 = time.perf_counter()
    n_files = len(ctx.files)
    ctx.say(f"[{i}/{total}] {name:<10} {EXPERIMENTS[name].title} ...")
    render(ctx, name)
    ctx.say(f"      {name} done in {time.perf_counter() - t0:.1f} s, "
            f"{len(ctx.files) - n_files} files")


def reproduce(out: str | Path = "results", only: Sequence[str] | None = None, *,
              plant: str = "paper", fidelity: str = "ideal", quick: bool = False,
              say: Callable[[str], None] = print, hardware_params=None,
              jobs: int = 1) -> Context:
    """Run the selected experiments and write their outputs to ``out``; returns the context.
    ``hardware_params`` replaces the qube-servo-2 preset of the hardware-like runs.  With
    ``jobs=2`` a second process runs part of the experiments (:mod:`.parallel`; the files are
    the same); ``jobs=1`` runs everything here."""
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ReproduceError(f"jobs must be a positive integer, got {jobs!r}")
    names = select(only)
    out = Path(out)
    ensure_dir(out)
    settings = dict(out=out, plant=plant, fidelity=fidelity, quick=quick,
                    hardware_params=hardware_params)
    lock = threading.Lock()

    def say_locked(s: str) -> None:  # the second process's lines come from another thread
        with lock:
            say(s)

    ctx = Context(say=say_locked, **settings)
    index = {name: i for i, name in enumerate(names, 1)}
    t_start = time.perf_counter()
    from furuta.studies.reproduce.parallel import SecondLane, merge, split  # needs this package

    first, second, last = split(names) if jobs > 1 and os.name == "posix" else (names, [], [])
    if not first or not second:
        first, second, last = names, [], []
    with ExitStack() as stack:
        lane = None
        if second:
            say_locked(f"a second process runs {', '.join(second)}")
            try:
                lane = stack.enter_context(SecondLane(settings, second, index, len(names),
                                                      say_locked, compilation_notices()))
            except OSError as exc:  # no second interpreter here
                say_locked(f"cannot start it ({exc.strerror or exc}): this process runs them")
                first, last = names, []
        for name in first:
            run_one(ctx, name, index[name], len(names))
        if lane is not None:
            for name, delta in lane.wait():
                merge(ctx, name, delta)
    for name in last:
        run_one(ctx, name, index[name], len(names))
    ctx.timings["total"] = time.perf_counter() - t_start
    return ctx


__all__ = ["EXPERIMENTS", "Experiment", "Context", "ReproduceError", "reproduce", "select"]
