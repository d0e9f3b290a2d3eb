"""``furuta robustness``: every controller over the uncertainty set."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
from types import SimpleNamespace

from furuta._io import atomic_write, failure_text, write_failure
from furuta.cli import COMMANDS
from furuta.cli.build import check_plant_option, controller_preset
from furuta.cli.checks import (
    BATCH_LIMIT,
    SINGLE_RUN_LIMIT,
    check_run_work,
    fmt_count,
    fmt_seconds,
    samples_of,
)
from furuta.cli.common import (
    CLIError,
    OutputError,
    check_output_folder,
    positive_count,
    seed_number,
)
from furuta.cli.options import (
    add_controller_preset_options,
    add_gains_option,
    add_preset_file_option,
)
from furuta.control.gains import ControllerError
from furuta.control.gainset import GainSetError, load_gain_set
from furuta.control.registry import CONTROLLERS, is_python
from furuta.plant.params import get_preset
from furuta.plant.uncertainty.v1 import RATES, RK4_STEP, T_FINAL
from furuta.studies.robustness import (
    markdown_table,
    ofat_table,
    run_ofat,
    run_study,
    study_controllers,
    write_outputs,
)
from furuta.studies.robustness.controllers import StudyController
from furuta.studies.robustness.study import (
    DEFAULT_UNCERTAINTY,
    UNCERTAINTY_SETS,
    ofat_factors,
    uncertainty_set,
)

#: initial angles of the one-factor-at-a-time analysis (``run_ofat``'s default)
OFAT_ANGLES = 24


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "robustness", help=COMMANDS["robustness"])
    p.add_argument("--samples", type=positive_count, default=200, help="number of sampled plants")
    p.add_argument("--seed", type=seed_number, default=0,
                   help="seed of the uncertainty sample (0 .. 2**64 - 1)")
    p.add_argument("--out", help="folder for robustness.md, robustness.json and PNG plots")
    p.add_argument("--plants", nargs="+", default=["paper", "rigid"], metavar="PLANT",
                   help="plant structures (default: paper rigid)")
    p.add_argument("--ofat", action="store_true",
                   help="also run the one-factor-at-a-time failure analysis (on the first "
                        "plant)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--yes", action="store_true",
                   help=f"run even if a run is more than {SINGLE_RUN_LIMIT:.0e} RK4 steps or the "
                        f"study more than {BATCH_LIMIT:.0e}")
    p.add_argument("--uncertainty", default=DEFAULT_UNCERTAINTY, choices=tuple(UNCERTAINTY_SETS),
                   help="the uncertainty set: measured (default; from the QUBE-Servo 3 records, "
                        "centred on qube-servo-3-identified, docs/uncertainty.md), population "
                        "(the identified QUBE-Servo 2 units, centred on qube-servo-2-identified, "
                        "docs/uncertainty.md) or v1 (the first set, centred on qube-servo-2, "
                        "docs/robustness.md)")
    p.add_argument("--bound", action="store_true",
                   help="also solve each sample's time-optimal swing-up (furuta optimal, about "
                        "4 s a sample and plant, cached) and give every swing-up time as a "
                        "multiple of it")
    p.add_argument("--controller", action="append", default=[], metavar="NAME",
                   help="a row of the study, repeatable (default: every built-in row): a "
                        "controller of furuta simulate --controller with its default gains "
                        "(tecs+lqr, simurlacra+lqr, ...), or the label of a built-in row "
                        "(\"TECS robust (gentle)\"); --gains adds rows to these")
    add_preset_file_option(p)  # the nominal plant of the study (default: the set's preset)
    add_controller_preset_options(p)
    add_gains_option(p, many=True)
    p.set_defaults(func=cmd_robustness, validate=validate_robustness)


def _steps(rate: float) -> int:
    """RK4 steps of one study run at ``rate`` (the study's substeps rule)."""
    substeps = max(1, math.ceil(1.0 / (rate * RK4_STEP) - 1e-9))
    return samples_of(T_FINAL, rate) * substeps


class RunFailed(CLIError):
    """A controller failed during the study (a Python controller's exception or non-finite
    voltage): one line, exit code 1, nothing written."""

    exit_code = 1


def validate_robustness(args) -> SimpleNamespace:
    plants = tuple(args.plants)
    for kind in plants:
        check_plant_option(kind)
        if plants.count(kind) > 1:
            raise CLIError(f"--plants names {kind} twice: give each plant once")
    if args.out is not None:
        check_output_folder(args.out)
    controllers = [*chosen_controllers(args.controller), *gain_set_controllers(args.gains)]
    name = controller_preset(args)
    design = None if name is None else get_preset(name)
    n_ctrl = len(controllers)
    runs = args.samples * n_ctrl * len(plants)
    per_run = max(_steps(r) for r in RATES)
    steps = runs * per_run
    detail = f"{fmt_count(args.samples)} samples x {n_ctrl} controllers x {len(plants)} plants"
    if args.ofat:
        python = [sc.label for sc in controllers if is_python(sc.name)]
        if python:
            raise CLIError(f"--ofat runs the compiled batch engine, which cannot call the Python "
                           f"controller {python[0]}: leave out --ofat or that row")
        factors = ofat_factors()
        steps += sum(n_ctrl * OFAT_ANGLES * _steps(f.rate) for f in factors)
        runs += len(factors) * n_ctrl * OFAT_ANGLES
        per_run = max(per_run, *(_steps(f.rate) for f in factors))
        detail += f", and {len(factors)} factors x {n_ctrl} x {OFAT_ANGLES} runs of --ofat"
    check_run_work(runs, per_run, args.yes, detail=detail, total=steps)
    solves = args.samples * len(plants)
    if args.bound and solves > BOUND_LIMIT and not args.yes:
        raise CLIError(f"--bound solves {fmt_count(solves)} time-optimal problems "
                       f"({fmt_count(args.samples)} samples x {len(plants)} plants), about "
                       f"{fmt_seconds(solves * BOUND_SECONDS)}; more than {BOUND_LIMIT} "
                       "needs --yes")
    return SimpleNamespace(plants=plants, controllers=tuple(controllers), design=design)


#: ``--bound`` without ``--yes``: at most this many time-optimal solves, about
#: ``BOUND_SECONDS`` each on one core (docs/optimal.md: two solves a sample from its own start)
BOUND_LIMIT = 2000
BOUND_SECONDS = 4.0


def chosen_controllers(names: list[str]) -> list[StudyController]:
    """The study's rows named by ``--controller`` (every built-in row without one): a built-in
    row by its label, or a registered controller with its default gains (the built-in row of
    that controller with the default gains if there is one, so that its label stays)."""
    rows = study_controllers()
    if not names:
        return list(rows)
    by_label = {sc.label: sc for sc in rows}
    defaults = {}
    for sc in rows:
        if not sc.gains and not sc.model_changes and not sc.compensate_damping:
            defaults.setdefault(sc.name, sc)
    out: list[StudyController] = []
    for name in names:
        if name in by_label:
            sc = by_label[name]
        elif name in CONTROLLERS:
            sc = defaults.get(name) or StudyController(name, name, {}, "registry defaults")
        else:
            raise CLIError(f"--controller {name!r} is neither a controller "
                           f"({', '.join(CONTROLLERS)}) nor a row of the study "
                           f"({'; '.join(by_label)})")
        if any(o.label == sc.label for o in out):
            raise CLIError(f"--controller {name} is given twice: give each row once")
        out.append(sc)
    return out


def gain_set_controllers(specs: list[str]) -> list[StudyController]:
    """One study controller per ``--gains`` (labels made unique); a gain set given twice (the
    same controller and gains, by any name) is refused: it would only repeat a row."""
    out: list[StudyController] = []
    labels = {sc.label for sc in study_controllers()}
    seen: dict[tuple, str] = {}
    for spec in specs:
        try:
            gs = load_gain_set(spec)
        except GainSetError as exc:
            raise CLIError(str(exc)) from None
        content = (gs.controller, tuple(sorted(gs.gains.items())))
        if content in seen:
            same = "is given twice" if seen[content] == spec else \
                f"and --gains {seen[content]} hold the same gain set"
            raise CLIError(f"--gains {spec} {same} ({gs.controller}, the same gains): give it "
                           "once")
        seen[content] = spec
        label, k = gs.name or os.path.basename(spec), 2
        while label in labels:
            label, k = f"{gs.name or os.path.basename(spec)} #{k}", k + 1
        labels.add(label)
        out.append(StudyController.from_gain_set(gs, label))
    return out


def _write(study, args, controllers) -> None:
    """The output files; if one cannot be written, none of the new ones is left."""
    out = args.out
    existed = os.path.isdir(out)
    before = set(os.listdir(out)) if existed else set()
    try:
        write_outputs(study, out)
        if args.ofat:
            atomic_write(os.path.join(out, "robustness_ofat.md"),
                         ofat_table(study.ofat, controllers).encode())
    except OSError as exc:
        if not existed:
            shutil.rmtree(out, ignore_errors=True)
        else:
            for name in set(os.listdir(out)) - before:
                with contextlib.suppress(OSError):
                    os.unlink(os.path.join(out, name))
        if write_failure(exc):  # disk full, I/O error: exit 1
            raise OutputError(failure_text(exc, out)) from None
        raise CLIError(f"cannot write {exc.filename or out}: {exc.strerror or exc}") from None


def cmd_robustness(args, plan: SimpleNamespace) -> int:
    plants = plan.plants
    # everything is computed before anything is written (no partial output on failure)
    nominal = get_preset(args.preset) if getattr(args, "preset", None) else None
    try:
        study = run_study(args.samples, args.seed, plants, progress=not args.json,
                          nominal=nominal, controllers=plan.controllers, design=plan.design,
                          uncertainty=args.uncertainty, bound=args.bound)
    except ControllerError as exc:  # a Python controller failed during its row
        raise RunFailed(str(exc)) from None
    if args.ofat:
        study.ofat = run_ofat(plant=plants[0], progress=not args.json,
                              nominal=uncertainty_set(args.uncertainty, nominal)[1],
                              controllers=plan.controllers, design=plan.design)
    if args.out is not None:
        _write(study, args, plan.controllers)
    if args.json:
        print(json.dumps({"settings": study.settings, "results": study.results,
                          **({"ofat": study.ofat} if args.ofat else {})}))
    else:
        print(markdown_table(study.results), end="")
        if args.ofat:
            print()
            print(ofat_table(study.ofat, plan.controllers), end="")
        if args.out is not None:
            print(f"wrote {os.path.join(args.out, 'robustness.md')} and plots")
    return 0
