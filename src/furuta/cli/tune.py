"""``furuta tune``: automatic robust gain tuning with CMA-ES over the uncertainty set
(:mod:`furuta.studies.tune`, docs/tuning.md)."""

from __future__ import annotations

import json
import math
import os
import shlex
import sys
from types import SimpleNamespace

from furuta._io import failure_text, files_under, undo_outputs, write_failure
from furuta.cli import COMMANDS
from furuta.cli.build import check_plant_option, controller_preset
from furuta.cli.checks import (
    BATCH_LIMIT,
    SINGLE_RUN_LIMIT,
    check_run_work,
    fmt_count,
    given,
    samples_of,
)
from furuta.cli.common import (
    SEED_MAX,
    CLIError,
    OutputError,
    check_output_folder,
    positive_count,
    positive_number,
    seed_number,
)
from furuta.cli.options import add_controller_preset_options
from furuta.control.gains import ControllerError
from furuta.control.gainset import NAMED, GainSetError, load_gain_set
from furuta.control.registry import CONTROLLERS, effective_gains, reads_damping, reads_model
from furuta.plant.params import FILE_PREFIX, ParameterError, get_preset, load_preset_file
from furuta.plant.uncertainty.measured import MEASURED_PRESET
from furuta.plant.uncertainty.v1 import HOLD, NOMINAL_PRESET, RATES, RK4_STEP, T_FINAL
from furuta.studies.robustness.controllers import StudyController
from furuta.studies.robustness.study import DEFAULT_UNCERTAINTY, UNCERTAINTY_SETS
from furuta.studies.sweep.backends import BackendError, DaskBackend, check_address
from furuta.studies.tune.objective import OBJECTIVES
from furuta.studies.tune.optimizer import SIGMA0, ReplayError, default_popsize
from furuta.studies.tune.problem import TuneDefinition
from furuta.studies.tune.run import run_tune
from furuta.studies.tune.space import FL_DP, TuneError, check_tunable, search_space
from furuta.studies.tune.store import GAINS_FILE, STATE_FILE, prepare_folder, read_state


def register(sub) -> None:
    p = sub.add_parser(
        "tune", help=COMMANDS["tune"],
        description="Search a controller's gains with CMA-ES for the highest success over a "
                    "training sample of the robustness study's uncertainty set (then the "
                    "fastest swing-up), re-measure the best on a held-out sample and write "
                    "DIR/gains.json, DIR/history.csv and DIR/convergence.png (docs/tuning.md).")
    g = p.add_argument_group("what is tuned")
    g.add_argument("--controller", default="tecs+lqr",
                   help=f"{', '.join(CONTROLLERS)} (default %(default)s)")
    g.add_argument("--gains", metavar="FILE",
                   help="start from this gain set (a gains.json of furuta tune, or a named set "
                        f"such as {', '.join(NAMED)}; it names the controller); default: the "
                        "registry's gains")
    g.add_argument("--param", action="append", default=[], metavar="NAME=LO:HI",
                   help="search NAME over [LO, HI] (repeatable; NAME=LO:HI:log or :lin sets the "
                        "scale); only these are searched. Default: every gain of the controller "
                        "with a declared search range, and fl_dp if the start gains set it")
    g.add_argument("--objective", default="success", choices=OBJECTIVES,
                   help="success (default: the most successes, then the fastest), time or "
                        "energy (docs/tuning.md)")
    g = p.add_argument_group("samples")
    g.add_argument("--samples", type=positive_count, default=100,
                   help="training samples (default 100)")
    g.add_argument("--seed", type=seed_number, default=0,
                   help="seed of the training sample and of the search (default 0)")
    g.add_argument("--heldout", type=positive_count, default=200,
                   help="held-out samples the best gains are re-measured on (default 200)")
    g.add_argument("--heldout-seed", type=seed_number,
                   help="seed of the held-out sample (default: --seed + 1)")
    g.add_argument("--uncertainty", default=DEFAULT_UNCERTAINTY, choices=tuple(UNCERTAINTY_SETS),
                   help="the uncertainty set: measured (default, docs/uncertainty.md) or v1 "
                        "(docs/robustness.md), as furuta robustness --uncertainty")
    g.add_argument("--plant", default="paper", help="plant structure (default paper)")
    g.add_argument("--preset", help=f"the nominal plant the samples are drawn around and the "
                                    f"controller is designed on (default: the set's, "
                                    f"{NOMINAL_PRESET} for v1, {MEASURED_PRESET} for measured)")
    g.add_argument("--preset-file", dest="preset_file", metavar="FILE",
                   help="the nominal plant from a preset file; replaces --preset")
    add_controller_preset_options(g)
    g.add_argument("--t-final", type=positive_number, default=T_FINAL,
                   help=f"duration of each run [s] (default {T_FINAL:g}, the study's)")
    g = p.add_argument_group("search")
    g.add_argument("--budget", type=positive_count, default=300, metavar="EVALS",
                   help="candidate evaluations, each over every training sample (default 300)")
    g.add_argument("--popsize", type=positive_count, metavar="N",
                   help="candidates per generation (default cma's 4 + 3 ln(gains))")
    g.add_argument("--out", required=True, metavar="DIR", help="output folder")
    g.add_argument("--resume", action="store_true",
                   help="continue the run stored in DIR (a larger --budget goes on searching)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="tcp://HOST:PORT of a dask.distributed scheduler for the evaluations")
    g.add_argument("--yes", action="store_true",
                   help=f"run even if a run is more than {SINGLE_RUN_LIMIT:.0e} RK4 steps or all "
                        f"runs more than {BATCH_LIMIT:.0e}")
    g.add_argument("--quiet", action="store_true", help="no progress lines")
    g.add_argument("--json", action="store_true", help="print the result as JSON")
    p.set_defaults(func=cmd_tune, validate=validate_tune)


def _nominal_preset(args) -> str:
    if args.preset is not None and args.preset_file is not None:
        raise CLIError("--preset and --preset-file both choose the parameters: give one")
    if args.preset_file is not None:
        try:
            load_preset_file(args.preset_file)
        except ParameterError as exc:
            raise CLIError(str(exc)) from None
        return FILE_PREFIX + os.path.abspath(args.preset_file)
    name = args.preset or UNCERTAINTY_SETS[args.uncertainty][1]
    try:
        get_preset(name)
    except ParameterError as exc:
        raise CLIError(str(exc)) from None
    return name


def _start(args) -> tuple[str, dict, str]:
    """The controller, the start gains and their name (``--gains`` or the registry's)."""
    if args.gains is None:
        return args.controller, {}, "registry defaults"
    try:
        gs = load_gain_set(args.gains)
    except GainSetError as exc:
        raise CLIError(str(exc)) from None
    if given(args, "controller") and args.controller != gs.controller:
        raise CLIError(f"--controller {args.controller} and --gains {args.gains} (a gain set of "
                       f"{gs.controller}) both choose the controller: give one")
    return gs.controller, dict(gs.gains), gs.name or args.gains


def _steps_per_run(t_final: float) -> int:
    """RK4 steps of the longest run at the study's rates and substeps."""
    return max(samples_of(t_final, r) * max(1, math.ceil(1.0 / (r * RK4_STEP) - 1e-9))
               for r in RATES)


def validate_tune(args) -> SimpleNamespace:
    """Every input of ``furuta tune``, checked without simulating or writing."""
    controller, start, start_name = _start(args)
    if controller not in CONTROLLERS:
        raise CLIError(f"unknown controller {controller!r}; choose from {', '.join(CONTROLLERS)}")
    try:
        check_tunable(controller)
    except TuneError as exc:
        raise CLIError(f"--controller {exc}") from None
    if not reads_model(controller):
        raise CLIError(f"--controller {controller} is a constant voltage: it has no feedback "
                       "to tune, and its runs never balance; tune a swing-up controller")
    used = effective_gains(controller) | ({FL_DP} if reads_damping(controller) else set())
    for key in start:
        if key not in used:
            raise CLIError(f"--gains {args.gains}: {key} has no effect on --controller "
                           f"{controller}")
    try:
        dims = search_space(controller, args.param, fl_dp=FL_DP in start)
    except TuneError as exc:
        raise CLIError(str(exc)) from None
    check_plant_option(args.plant)
    preset = _nominal_preset(args)
    design = controller_preset(args)
    if args.t_final <= HOLD:
        raise CLIError(f"--t-final {args.t_final:g} s: a run succeeds only if it is caught and "
                       f"held for the last {HOLD:g} s, so it must be longer than {HOLD:g} s")
    popsize = args.popsize or default_popsize(len(dims))
    if popsize < 2:
        raise CLIError("--popsize must be >= 2 (CMA-ES ranks the candidates of a generation)")
    if args.budget < popsize:
        raise CLIError(f"--budget {args.budget} is less than one generation of {popsize} "
                       "candidates: give at least that many (or a smaller --popsize)")
    heldout_seed = (args.seed + 1) % (SEED_MAX + 1) if args.heldout_seed is None \
        else args.heldout_seed
    if heldout_seed == args.seed:
        raise CLIError(f"--heldout-seed {heldout_seed} is the training --seed: the held-out "
                       "sample must be another draw")
    if args.scheduler is not None:
        try:
            check_address(args.scheduler)
        except BackendError as exc:
            raise CLIError(str(exc)) from None
    check_output_folder(args.out)
    try:
        defn = TuneDefinition(
            controller=controller, dims=dims, start=start, start_name=start_name,
            objective=args.objective, samples=args.samples, seed=args.seed,
            heldout=args.heldout, heldout_seed=heldout_seed, budget=args.budget,
            popsize=popsize, sigma0=SIGMA0, plant=args.plant, preset=preset,
            controller_preset=design, t_final=args.t_final, uncertainty=args.uncertainty)
        prepare_folder(args.out, defn, args.resume)
    except TuneError as exc:
        raise CLIError(str(exc)) from None
    # every candidate is built within the ranges: the start and the corners of the box
    try:
        on = get_preset(design or preset)
        for gains in (dict(start), defn.gains_at([0.0] * len(dims)),
                      defn.gains_at([1.0] * len(dims))):
            StudyController.from_gain_set(defn.gain_set(gains)).pack(on)
    except (ControllerError, ParameterError, ValueError, ArithmeticError) as exc:
        raise CLIError(f"the controller cannot be built: {exc}") from None
    per_run = _steps_per_run(args.t_final)
    runs = (defn.generations * popsize + 1) * args.samples + 2 * args.heldout
    detail = (f"{defn.generations} generations x {popsize} candidates x "
              f"{fmt_count(args.samples)} samples, and 2 x {fmt_count(args.heldout)} held-out "
              f"runs, of {fmt_count(per_run)} steps")
    steps = check_run_work(runs, per_run, args.yes, detail=detail)
    return SimpleNamespace(defn=defn, steps=steps)


def _interrupted(args, defn: TuneDefinition) -> int:
    """Ctrl-C: one line saying what is stored and how to go on."""
    stored = 0
    if os.path.isfile(os.path.join(args.out, STATE_FILE)):
        try:
            stored = len(read_state(args.out, defn)[1])
        except TuneError:
            stored = 0
    argv = list(getattr(args, "argv", []) or [])
    again = shlex.join(["furuta", *argv, *([] if "--resume" in argv else ["--resume"])])
    print(f"furuta tune: interrupted; {stored} of {defn.generations} generations are stored in "
          f"{args.out}: continue with {again}", file=sys.stderr)
    return 130


def _write_failed(args, defn: TuneDefinition, exc: OSError, before) -> OutputError:
    """A write failed (disk full, I/O error): the stored generations stay (``tune.json`` is
    written whole, atomically) for ``--resume``; the outputs of this run and the temporaries
    go, and without a stored generation so does the folder this run created."""
    out, stored = args.out, 0
    if os.path.isfile(os.path.join(out, STATE_FILE)):
        try:
            stored = len(read_state(out, defn)[1])
        except TuneError:
            stored = 0
    if stored:
        undo_outputs(out, (before or set()) | {os.path.join(out, STATE_FILE)})
        argv = list(getattr(args, "argv", []) or [])
        again = shlex.join(["furuta", *argv, *([] if "--resume" in argv else ["--resume"])])
        return OutputError(f"furuta tune: {failure_text(exc)}; {stored} of {defn.generations} "
                           f"generations are stored in {out}: make room and continue with "
                           f"{again}")
    undo_outputs(out, before)
    return OutputError(f"furuta tune: {failure_text(exc)}; nothing was kept")


def _cell(sc: dict) -> str:
    lo, hi = sc["ci95"]
    t = sc["median_settle_time"]
    return (f"{100 * sc['success_rate']:5.1f}% ({100 * lo:.0f}-{100 * hi:.0f}%) "
            f"{'-' if t is None else f'{t:.2f} s':>7}")


def cmd_tune(args, plan: SimpleNamespace) -> int:
    defn = plan.defn
    command = shlex.join(["furuta", *(getattr(args, "argv", None) or [])])
    backend = None
    try:
        if args.scheduler:
            try:
                backend = DaskBackend(args.scheduler)
            except BackendError as exc:
                raise CLIError(str(exc)) from None
        before = files_under(args.out) if os.path.isdir(args.out) else None
        try:
            result = run_tune(defn, args.out, resume=args.resume, backend=backend,
                              progress=not (args.quiet or args.json), command=command)
        except OSError as exc:
            if not write_failure(exc):
                raise
            raise _write_failed(args, defn, exc, before) from None
    except KeyboardInterrupt:
        return _interrupted(args, defn)
    except BackendError as exc:
        raise CLIError(str(exc)) from None
    except ReplayError as exc:  # e.g. a search of one gain stored before it was padded
        raise CLIError(f"--resume: {exc}: continue it with that version, or use a new "
                       "--out") from None
    finally:
        if backend is not None:
            backend.close()
    path = os.path.join(args.out, GAINS_FILE)
    if args.json:
        print(json.dumps({"controller": defn.controller, "gains": result.gains,
                          "train": result.train, "held_out": result.heldout,
                          "start": result.start, "evaluations": result.evaluations,
                          "stop": result.stop, "gains_file": path}))
        return 0
    print(f"{defn.controller} tuned: {len(result.generations)} generations, "
          f"{result.evaluations} evaluations (stop: {result.stop}), objective {defn.objective}")
    rows = [("", f"train ({defn.samples} samples, seed {defn.seed})",
             f"held-out ({defn.heldout} samples, seed {defn.heldout_seed})"),
            ("start", _cell(result.start["train"]), _cell(result.start["held_out"])),
            ("tuned", _cell(result.train), _cell(result.heldout))]
    width = max(len(r[1]) for r in rows) + 3
    for label, a, b in rows:
        print(f"  {label:6s} {a:{width}s}{b}")
    print("  gains: " + " ".join(f"{k}={v:.4g}" for k, v in result.gains.items()))
    print(f"  wrote {path}, {os.path.join(args.out, 'history.csv')}, "
          f"{os.path.join(args.out, 'convergence.png')}; use with --gains {path}")
    return 0
