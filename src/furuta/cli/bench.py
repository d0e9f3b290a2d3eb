"""``furuta bench``: speed figures (never timed tests)."""

from __future__ import annotations

import json

from furuta.cli import COMMANDS
from furuta.cli.parsing import CLIError


def register(sub) -> None:
    p = sub.add_parser("bench", help=COMMANDS["bench"])
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--no-batch", action="store_true", help="skip the batch benchmark")
    p.add_argument("--startup", action="store_true",
                   help="instead: whole-process wall times a user waits (start-up, first-run "
                   "compilation on an empty cache, warm simulate and sweep)")
    p.add_argument("--warm-only", action="store_true",
                   help="with --startup: skip the empty-cache figures (minutes)")
    p.add_argument("--cold-reproduce", action="store_true",
                   help="with --startup: also time the first `furuta reproduce` on an empty "
                   "cache (several minutes)")
    p.add_argument("--baseline", metavar="DIR",
                   help="with --startup: also measure the source tree DIR (e.g. a git worktree "
                   "of an older commit), alternating with this installation: before/after")
    p.set_defaults(func=cmd_bench, validate=validate_bench)


def validate_bench(args) -> None:
    """Every input checked before anything runs: the --startup options need --startup, and the
    baseline must be a furuta source tree."""
    if not args.startup:
        for flag in ("warm_only", "cold_reproduce", "baseline"):
            if getattr(args, flag):
                raise CLIError(f"--{flag.replace('_', '-')} needs --startup")
    elif args.no_batch:
        raise CLIError("--no-batch applies to the throughput benchmark, not to --startup")
    elif args.warm_only and args.cold_reproduce:
        raise CLIError("--cold-reproduce measures an empty cache, which --warm-only skips")
    if args.baseline is not None:
        from furuta.studies.startup import check_baseline  # lazy: start-up time

        try:
            check_baseline(args.baseline)
        except ValueError as exc:
            raise CLIError(str(exc)) from None


def cmd_bench(args, plan=None) -> int:
    if args.startup:
        from furuta.studies.startup import run_startup  # lazy: start-up time

        res = run_startup(cold=not args.warm_only, reproduce=args.cold_reproduce,
                          repeat=2 if args.quick else 3, progress=not args.json,
                          baseline=args.baseline)
        if args.json:
            print(json.dumps(res))
        return 0
    from furuta.studies.bench import run_bench  # the benchmark imports scipy and numba tools

    res = run_bench(quick=args.quick, batch=not args.no_batch, progress=not args.json)
    if args.json:
        print(json.dumps(res))
    return 0
