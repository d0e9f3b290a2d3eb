"""``furuta sweep``: grid and random studies (:mod:`furuta.studies.sweep`).

The whole command-line parser imports this module, so nothing here (nor in the sweep modules it
imports) loads pandas, pyarrow, matplotlib or dask at import time.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shlex
import sys
import warnings
from types import SimpleNamespace

from furuta._io import failure_text, write_failure
from furuta.cli import COMMANDS
from furuta.cli.build import (
    check_plant_option,
    controller_gains,
    controller_preset,
    effective_rate,
    param_changes,
)
from furuta.cli.checks import (
    BATCH_LIMIT,
    RANDOM_SENSORS,
    SINGLE_RUN_LIMIT,
    check_controller_options,
    check_run_work,
    draws_noise,
    effective_gains,
    fmt_count,
    gain_set_flag,
    given,
    initial_state,
    seed_has_no_effect,
)
from furuta.cli.common import (
    CLIError,
    OutputError,
    check_output_folder,
    finite_number,
    positive_count,
    positive_number,
    seed_number,
)
from furuta.cli.options import add_controller_options, add_plant_options
from furuta.cli.tracking import TRAJ_LQR, PlanFailed, check_tracking_options
from furuta.control.gains import ControllerError
from furuta.control.registry import GAINS, planned, reads_damping
from furuta.plant.params import ParameterError
from furuta.studies.sweep.backends import BackendError, DaskBackend, LocalBackend, check_address
from furuta.studies.sweep.definition import (
    MC_DEFAULT,
    MC_PREFIX,
    GridDim,
    SweepDefinition,
    SweepError,
    kind_of,
    parse_grid,
    parse_sample,
    plant_field,
)
from furuta.studies.sweep.painter import Painter
from furuta.studies.sweep.plots import makes_figures
from furuta.studies.sweep.prepare import prepared
from furuta.studies.sweep.run import LONG_SWEEP_S, calibrate, fmt_duration, run_sweep, total_steps
from furuta.studies.sweep.store import (
    DEFN_FILE,
    chunks_to_compute,
    missing_chunks,
    prepare_folder,
    undo_failed_write,
)
from furuta.studies.sweep.validate import check_values, make_definition, run_samples

#: RK4 steps the time estimate's calibration may take (it runs up to 64 of the sweep's runs,
#: twice, shortened to fit)
PROBE_STEPS = 5 * 10**6


def register(subparsers) -> None:
    """Add ``furuta sweep`` to the ``furuta`` command line."""
    p = subparsers.add_parser(
        "sweep", help=COMMANDS["sweep"],
        description="Run many closed-loop runs over a grid (--param) and/or random samples "
                    "(--sample, --mc) and write DIR/runs.parquet, DIR/summary.json and plots.")
    add_plant_options(p)
    add_controller_options(p)
    g = p.add_argument_group("sweep")
    g.add_argument("--margin", type=finite_number, metavar="F",
                   help=f"{TRAJ_LQR}: the share of the voltage limit its swing-up is planned at "
                        "(default 0.85; sweep it with --param margin=...)")
    g.add_argument("--param", action="append", default=[], metavar="NAME=START:STOP:N",
                   help="grid dimension (repeatable; the grid is the Cartesian product)")
    g.add_argument("--sample", action="append", default=[], metavar="NAME=LOW:HIGH",
                   help="uniform random dimension (repeatable; needs --samples)")
    g.add_argument("--samples", type=positive_count, metavar="N",
                   help="random replicates (per grid point when combined with --param)")
    g.add_argument("--mc", type=positive_number, metavar="PCT",
                   help=f"Monte Carlo: perturb {', '.join(MC_DEFAULT)} uniformly by up to "
                        "+-PCT %% each (the controller keeps the nominal model)")
    g.add_argument("--seed", type=seed_number, default=0,
                   help="global seed (default 0; up to 2**64 - 1)")
    g.add_argument("--x0", nargs=4, type=finite_number, metavar=("TH", "AL", "THD", "ALD"),
                   help="base initial state (default 0 0.1 0 0)")
    g.add_argument("--alpha0", type=finite_number, help="base initial pendulum angle")
    g.add_argument("--t-final", type=positive_number, default=10.0, help="duration of each run [s]")
    g.add_argument("--out", required=True, metavar="DIR", help="output folder")
    g.add_argument("--chunk-size", type=positive_count, metavar="RUNS",
                   help="runs per stored chunk (default: about 5e6 RK4 steps)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="tcp://HOST:PORT of a running dask.distributed scheduler")
    g.add_argument("--resume", action="store_true",
                   help="continue the sweep stored in DIR (only missing chunks are computed)")
    g.add_argument("--yes", action="store_true",
                   help=f"run even if a run is more than {SINGLE_RUN_LIMIT:.0e} RK4 steps, all "
                        f"runs more than {BATCH_LIMIT:.0e} or estimated > 30 min")
    g.add_argument("--dry-run", action="store_true",
                   help="print the plan and the time estimate, write nothing")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_sweep, validate=validate_sweep)


def definition_from_args(args, *, check: bool = True) -> SweepDefinition:
    """The definition of the parsed options (:class:`CLIError` if not valid); with
    ``check=False`` its values are not yet checked against the plant and the controller
    (:func:`~furuta.studies.sweep.validate.check_values`)."""
    x0 = initial_state(args)
    sets = list(param_changes(args).items())
    try:
        return make_definition(
            controller=args.controller, plant=args.plant, preset=args.preset, sets=sets,
            fidelity=args.fidelity, rate=effective_rate(args), substeps=args.substeps,
            controller_plant=args.controller_plant, compensate_damping=args.compensate_damping,
            fl_dp=args.fl_dp, controller_preset=controller_preset(args),
            margin=getattr(args, "margin", None),
            gains={k: v for k, v in controller_gains(args).items() if v is not None}, x0=x0,
            t_final=args.t_final, grid=[parse_grid(s) for s in args.param],
            sample=[parse_sample(s) for s in args.sample], samples=args.samples,
            seed=args.seed, mc=args.mc, chunk_size=args.chunk_size, check=check)
    except SweepError as exc:
        raise CLIError(str(exc)) from None


def _flag_setting(args, name: str) -> str | None:
    """The option, besides the sweep, that sets the swept ``name`` (None if none does)."""
    kind = kind_of(name)
    if name == "margin":
        return "--margin" if getattr(args, "margin", None) is not None else None
    if kind == "gain":
        if gain_set_flag(args, name):
            return gain_set_flag(args, name)
        if name == "fl_dp":
            return "--fl-dp" if args.fl_dp is not None else None
        if name == "arm_limit":
            return ("--no-arm-limit" if args.no_arm_limit else
                    "--arm-limit" if args.arm_limit is not None else None)
        if name in ("kick_voltage", "kick_time"):
            return "--kick" if args.kick is not None else None
        info = GAINS[name][1]
        return info.flag if info.cli and getattr(args, name, None) is not None else None
    if kind == "x0":
        if args.x0 is not None:
            return "--x0"
        return "--alpha0" if name == "alpha0" and args.alpha0 is not None else None
    if kind == "plant":
        if name == "v_max" and args.v_max is not None:
            return "--v-max"
        return f"--set {name}" if any(k == name for k, _ in args.sets) else None
    if kind == "rate":
        return "--rate" if args.rate is not None else None
    return None  # mc_*: relative to the base value; sensors replace the fidelity's


def check_sweep_options(args, defn: SweepDefinition) -> None:
    """A swept name also set by a flag, ``--mc`` with its own parameters sampled, a swept gain
    the controller does not read: one line naming both."""
    explicit = {spec.partition("=")[0].strip() for spec in (*args.param, *args.sample)}
    for dim in defn.dims:
        name = dim.name
        if name not in explicit:
            continue  # a dimension of --mc
        option = "--param" if isinstance(dim, GridDim) else "--sample"
        flag = _flag_setting(args, name)
        if flag:
            raise CLIError(f"{option} {name}=... sweeps {name}, which {flag} also sets: give "
                           "one of them")
        if args.mc is not None and name.startswith(MC_PREFIX) \
                and plant_field(name) in MC_DEFAULT:
            raise CLIError(f"{option} {name}=... and --mc both perturb "
                           f"{plant_field(name)}: give one of them (--mc perturbs "
                           f"{', '.join(MC_DEFAULT)})")
        if kind_of(name) == "gain":
            used = (defn.controller == TRAJ_LQR if name == "margin" else
                    reads_damping(defn.controller) and not planned(defn.controller)
                    if name == "fl_dp" else name in effective_gains(defn.controller))
            if not used:
                raise CLIError(f"{option} {name}=... has no effect on --controller "
                               f"{defn.controller}: sweep a gain it uses")


def _probe(defn: SweepDefinition) -> SweepDefinition:
    """The definition the calibration times: the sweep's own, with runs short enough that the
    calibration stays under :data:`PROBE_STEPS` RK4 steps."""
    n = min(64, defn.n_runs)
    t = min(defn.t_final, 1.0)
    if n * t * defn.max_rate * defn.substeps <= PROBE_STEPS:
        return defn
    return dataclasses.replace(defn, t_final=PROBE_STEPS / (n * defn.max_rate * defn.substeps))


def describe(defn: SweepDefinition) -> str:
    """One line: the runs, the controller, the dimensions and the chunks."""
    parts = [f"{d.name} {d.start:g}..{d.stop:g} ({d.n})" for d in defn.grid]
    parts += [f"{s.name} U[{s.low:g}, {s.high:g})" for s in defn.sample]
    reps = ""
    if defn.samples > 1:
        reps = (f" ({defn.n_grid} grid points x {defn.samples} samples)" if defn.grid
                else f" ({defn.samples} samples)")
    design = (f", designed on {defn.controller_preset}" if defn.controller_preset else "")
    return (f"{defn.n_runs} runs{reps} of {defn.controller} on {defn.preset}{design} "
            f"({defn.t_final:g} s each; {'; '.join(parts) or 'base settings only'}), "
            f"{defn.n_chunks} chunks of {defn.chunk_size}")


def validate_sweep(args) -> SimpleNamespace:
    """Every input of ``furuta sweep``, checked without running, connecting or writing: the
    options, their conflicts, the output folder, the scheduler's address and the size of the
    work (exact RK4 steps, refused above :data:`~furuta.cli.checks.BATCH_LIMIT` unless
    ``--yes``).  When the sweep is to run (``args.work``, not ``--dry-run``), the process that
    will draw its figures starts before the last, slowest check (it writes nothing until asked;
    the plan holds it)."""
    check_plant_option(args.plant)
    if not check_tracking_options(args):
        check_controller_options(args)
    check_output_folder(args.out)
    if args.scheduler is not None:
        try:
            check_address(args.scheduler)
        except BackendError as exc:
            raise CLIError(str(exc)) from None
    defn = definition_from_args(args, check=False)
    check_sweep_options(args, defn)
    try:
        prepare_folder(args.out, defn, args.resume)
    except SweepError as exc:
        raise CLIError(str(exc)) from None
    per_run = run_samples(defn, defn.max_rate) * defn.substeps
    steps = defn.n_runs * per_run
    if steps > BATCH_LIMIT and not args.yes and not args.dry_run \
            and os.path.isfile(os.path.join(args.out, DEFN_FILE)):
        todo = chunks_to_compute(args.out, defn)  # resuming: only what is missing counts
        steps = sum(defn.chunk_range(k)[1] - defn.chunk_range(k)[0] for k in todo) * per_run
    if not args.dry_run:
        check_run_work(defn.n_runs, per_run, args.yes, total=steps,
                       detail=f"{defn.n_runs:,} runs of at most {fmt_count(per_run)} steps")
    # when the sweep is to run, its figures' process imports matplotlib from now on, while this
    # one designs the controllers, loads the kernels and computes (furuta.studies.sweep.painter)
    painter = Painter(enabled=bool(getattr(args, "work", False)) and not args.dry_run
                      and makes_figures(defn)).start()
    try:
        check_values(defn)
        swept = {d.name for d in defn.dims}
        if given(args, "seed") and not defn.sample and not swept & set(RANDOM_SENSORS) \
                and not draws_noise(prepared(defn).sensors):
            warnings.warn(seed_has_no_effect("sweep", "no --sample, no --mc, and its sensors "
                                             "add no noise and no sample-time jitter"),
                          stacklevel=1)
        if defn.controller == TRAJ_LQR:  # every value checked: the plans, before any run
            plan_sweep(prepared(defn), quiet=args.json)
    except SweepError as exc:
        painter.close()
        raise CLIError(str(exc)) from None
    except BaseException:
        painter.close()
        raise
    return SimpleNamespace(defn=defn, steps=steps, painter=painter)


def plan_sweep(prep, quiet: bool = False) -> int:
    """Make the plans of a sweep of ``traj+lqr`` (:mod:`furuta.studies.sweep.planned`), one
    progress line each on stderr (none when ``quiet``); a plan that IPOPT cannot solve is one
    line naming its status, exit code 1.  Returns the number of plans."""
    from furuta.studies.optimal.tracking.design import OptimalError, PlanError  # lazy: CasADi

    def report(i: int, n: int, settings) -> None:
        rate, margin, _ = settings
        if not quiet:
            first = (" (a plan solve of a few seconds each the first time, then cached)"
                     if i == 0 else "")
            print(f"furuta sweep: {TRAJ_LQR}: plan {i + 1}/{n} at {rate:g} Hz, margin "
                  f"{margin:g}{first}", file=sys.stderr, flush=True)

    try:
        return prep.plan_all(report)
    except PlanError as exc:
        raise PlanFailed(f"{TRAJ_LQR}: {exc}") from None
    except (OptimalError, ValueError) as exc:
        raise CLIError(f"{TRAJ_LQR}: {exc}") from None


def _interrupted(args, defn: SweepDefinition) -> int:
    """Ctrl-C: one line saying what is stored and how to go on."""
    stored = 0
    if os.path.isfile(os.path.join(args.out, DEFN_FILE)):
        stored = defn.n_chunks - len(missing_chunks(args.out, defn))
    argv = list(getattr(args, "argv", []) or [])
    again = shlex.join(["furuta", *argv, *([] if "--resume" in argv else ["--resume"])])
    if stored:
        print(f"furuta sweep: interrupted; {stored} of {defn.n_chunks} chunks are stored in "
              f"{args.out}: continue with {again}", file=sys.stderr)
    else:
        print(f"furuta sweep: interrupted before any chunk was stored; {again} starts it "
              "again", file=sys.stderr)
    return 130


def _write_failed(args, defn: SweepDefinition, exc: OSError, existed: bool) -> OutputError:
    """A write failed (disk full, I/O error): the one line, after the folder is cleaned up
    (:func:`~furuta.studies.sweep.store.undo_failed_write`)."""
    kept = undo_failed_write(args.out, defn, existed=existed)
    argv = list(getattr(args, "argv", []) or [])
    again = shlex.join(["furuta", *argv, *([] if "--resume" in argv else ["--resume"])])
    if kept:
        return OutputError(f"furuta sweep: {failure_text(exc)}; {kept} of {defn.n_chunks} "
                           f"chunks are stored in {args.out}: make room and continue with "
                           f"{again}")
    return OutputError(f"furuta sweep: {failure_text(exc)}; nothing was kept")


def cmd_sweep(args, plan: SimpleNamespace) -> int:
    defn = plan.defn
    todo = chunks_to_compute(args.out, defn)
    painter = getattr(plan, "painter", None) or Painter(enabled=makes_figures(defn)
                                                         and not args.dry_run)
    try:
        backend = DaskBackend(args.scheduler) if args.scheduler else LocalBackend()
    except BackendError as exc:
        painter.close()
        raise CLIError(str(exc)) from None
    try:
        sps = calibrate(_probe(defn)) * backend.speed_factor()
        est = total_steps(defn, todo) / sps
        if args.dry_run and args.json:
            print(json.dumps({"runs": defn.n_runs, "chunks": defn.n_chunks,
                              "chunks_to_compute": len(todo), "chunk_size": defn.chunk_size,
                              "rk4_steps_at_most": plan.steps, "steps_per_s": sps,
                              "estimated_s": est, "backend": backend.describe(),
                              "hash": defn.hash}))
            return 0
        if est > LONG_SWEEP_S and not args.yes and not args.dry_run:  # before any other line
            raise CLIError(f"this sweep ({describe(defn)}) would take about "
                           f"{fmt_duration(est)} (h:mm:ss) at {sps:.3g} RK4 steps/s; add --yes "
                           "to run it anyway")
        say = (lambda m: None) if args.json else (lambda m: print(m, file=sys.stderr))
        say(f"furuta sweep: {describe(defn)}; {len(todo)} chunks to compute, estimated "
            f"{fmt_duration(est)} at {sps:.3g} steps/s on {backend.describe()}")
        if args.dry_run:
            return 0
        existed = os.path.isdir(args.out)
        try:
            result = run_sweep(args.out, defn, backend, progress=not args.quiet,
                               painter=painter)
        except OSError as exc:
            if not write_failure(exc):
                raise
            raise _write_failed(args, defn, exc, existed) from None
        except BackendError as exc:
            raise CLIError(str(exc)) from None
        except (ControllerError, ParameterError) as exc:  # a value between the checked ones
            raise CLIError(f"a run could not be set up: {exc}") from None
    except KeyboardInterrupt:
        return _interrupted(args, defn)
    finally:
        painter.close()
        backend.close()
    if args.json:
        print(json.dumps({k: v for k, v in result.summary.items() if k != "definition"}))
        return 0
    c = result.caught_at
    caught = "never caught" if c is None else (f"caught {100 * result.caught_rate:.1f}% "
                                              f"(median at {c['median']:.2f} s)")
    print(f"{result.runs} runs of {defn.controller}: balanced "
          f"{100 * result.success_rate:.1f}%, {caught}")
    bp = result.best_grid_point
    if bp is not None:
        print("  best grid point: " + ", ".join(
            f"{k}={v:.4g}" for k, v in bp.items() if k not in ("success_rate", "mean_caught_at"))
              + f" (success {100 * bp['success_rate']:.0f}%)")
    print(f"  wrote {', '.join(os.path.join(args.out, f) for f in result.files)}")
    return 0
