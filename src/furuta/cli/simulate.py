"""``furuta simulate``: one closed-loop run, its metrics, and optionally its trajectory, plot
and animation."""

from __future__ import annotations

import json
import warnings
from types import SimpleNamespace

from furuta.cli import COMMANDS
from furuta.cli.build import (
    build_from_args,
    check_plant_option,
    controller_gains,
    controller_nominal,
    effective_rate,
    resolve_params,
)
from furuta.cli.checks import (
    SAMPLE_BYTES,
    SINGLE_RUN_LIMIT,
    SINGLE_RUN_SPEED,
    check_controller_options,
    check_memory,
    check_samples,
    check_voltages,
    check_work,
    draws_noise,
    fmt_count,
    given,
    initial_state,
    run_steps,
    seed_has_no_effect,
)
from furuta.cli.common import (
    CLIError,
    check_output_path,
    write_files,
)
from furuta.cli.common import finite_number as _number
from furuta.cli.common import positive_number as _positive
from furuta.cli.common import seed_number as _seed
from furuta.cli.options import add_controller_options, add_plant_options
from furuta.cli.tracking import TRAJ_LQR, check_tracking_options, plan_tracking
from furuta.constants import DEFAULT_CONTROLLER, TRACKING_MARGIN
from furuta.control.registry import is_python
from furuta.sim.result import SimulationError
from furuta.sim.single import simulate
from furuta.viz.animation import AnimationError, animate, check_animation_path
from furuta.viz.plotting import plot_result, save_figure

OUTPUTS = (("output", (".csv", ".npz"), "--output"), ("plot", (".png", ".svg", ".pdf"), "--plot"),
           ("animate", (".gif", ".mp4"), "--animate"))


def register(sub) -> None:
    p = sub.add_parser("simulate", help=COMMANDS["simulate"])
    add_plant_options(p)
    add_controller_options(p, default=DEFAULT_CONTROLLER)
    g = p.add_argument_group("run")
    g.add_argument("--x0", nargs=4, type=_number, metavar=("TH", "AL", "THD", "ALD"),
                   help="initial state [rad, rad, rad/s, rad/s]")
    g.add_argument("--alpha0", type=_number, help="initial pendulum angle (x0 = [0, RAD, 0, 0];"
                   " default 0.1)")
    g.add_argument("--t-final", type=_positive, default=15.0, help="duration [s]")
    g.add_argument("--engine", default="compiled", choices=("compiled", "python", "scipy"),
                   help="simulation engine")
    g.add_argument("--seed", type=_seed, default=0, help="noise seed (0 .. 2**64 - 1)")
    g.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    g.add_argument("--output", help="write the trajectory to FILE.csv or FILE.npz")
    g.add_argument("--plot", help="write a plot to FILE.png (or .svg/.pdf)")
    g.add_argument("--animate", help="write an animation to FILE.gif or FILE.mp4")
    g.add_argument("--yes", action="store_true",
                   help=f"run even if the run is longer than {SINGLE_RUN_LIMIT:.0e} RK4 steps")
    g.add_argument("--margin", type=_number, metavar="F",
                   help=f"{TRAJ_LQR}: the share of the voltage limit its swing-up is planned at "
                        f"(default {TRACKING_MARGIN:g}; docs/tracking.md)")
    p.set_defaults(func=cmd_simulate, validate=validate_simulate)


def validate_simulate(args) -> SimpleNamespace:
    """Every input of ``furuta simulate``, checked without simulating; the run's plan."""
    check_plant_option(args.plant)
    for dest, suffixes, flag in OUTPUTS:
        path = getattr(args, dest)
        if path is not None:
            check_output_path(path, suffixes, flag)
    if args.animate is not None:
        try:
            check_animation_path(args.animate)
        except AnimationError as exc:
            raise CLIError(f"--animate: {exc}") from None
    tracking = check_tracking_options(args)
    if not tracking:
        check_controller_options(args)
    params, sensors, nominal = resolve_params(args)
    if given(args, "seed") and not draws_noise(sensors):
        warnings.warn(seed_has_no_effect("run", "its sensors add no noise and no "
                                         "sample-time jitter"), stacklevel=1)
    if tracking:  # designed when the run starts (a plan solve, then cached)
        controller, model_params, compensate = None, controller_nominal(args, nominal)[0], False
    else:
        controller, model_params, compensate = build_from_args(args, nominal)
    # after the build, so a gain's own bounds are named first
    check_voltages(controller_gains(args), params.v_max)
    x0 = initial_state(args)
    rate = effective_rate(args)
    n = check_samples(args.t_final, rate)
    if args.engine == "scipy" and given(args, "substeps"):
        raise CLIError("--substeps has no effect with --engine scipy (solve_ivp chooses its own "
                       "steps)")
    # a Python controller runs in the stepped loop whatever --engine says: priced at its speed
    engine = "python" if is_python(args.controller) and args.engine == "compiled" else args.engine
    steps, detail = run_steps(n, args.substeps, engine)
    check_work(steps, args.yes, limit=SINGLE_RUN_LIMIT, speed=SINGLE_RUN_SPEED, detail=detail)
    check_memory((n + 1) * SAMPLE_BYTES, f"the trajectory of {fmt_count(n + 1)} samples",
                 "lower --rate or --t-final")
    if tracking:  # planned once every input is checked (a plan solve, then cached)
        controller = plan_tracking(args, model_params, rate, sensors)
    return SimpleNamespace(params=params, sensors=sensors, controller=controller,
                           model_params=model_params, compensate=compensate, x0=x0, rate=rate,
                           tracking=tracking)


def _num(v, spec: str, unit: str) -> str:
    """``v`` formatted with its unit, or ``n/a`` for a metric without a value (a sum that
    overflowed on a diverging run)."""
    return "n/a" if v is None else f"{format(v, spec)} {unit}"


def cmd_simulate(args, plan: SimpleNamespace) -> int:
    ctrl = plan.controller
    try:
        res = simulate(params=plan.params, plant=args.plant, controller=ctrl,
                       controller_params=plan.model_params,
                       controller_plant=args.controller_plant, compensate_damping=plan.compensate,
                       x0=plan.x0, t_final=args.t_final, rate=plan.rate, substeps=args.substeps,
                       sensors=plan.sensors, seed=args.seed, engine=args.engine,
                       allow_long=args.yes)
    except (SimulationError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    res.settings["controller_name"] = args.controller
    title = f"{args.controller} on {args.plant} ({args.preset})"

    write_files([
        (args.output, res.save),
        (args.plot, lambda path: save_figure(plot_result(res, title=title), path)),
        (args.animate, lambda path: animate(res, path, progress=not args.json)),
    ])
    design = getattr(args, "controller_preset", None)
    if args.json:
        print(json.dumps({**res.metrics, "controller": args.controller, "plant": args.plant,
                          "preset": args.preset,
                          **({"controller_preset": design} if design else {})}))
    else:
        m = res.metrics
        caught = "never" if m["caught_at"] is None else f"{m['caught_at']:.3f} s"
        print(f"{args.controller} on the {args.plant} plant ({args.preset}, {args.fidelity}), "
              f"{args.t_final:g} s at {plan.rate:g} Hz"
              + (f"; controller designed on {design}" if design else ""))
        print(f"  status {m['status']}; caught {caught}; balanced {m['balanced']}; "
              f"swings {m['swings']}")
        print(f"  max|theta| {_num(m['max_abs_theta'], '.3f', 'rad')}; peak|V| "
              f"{_num(m['peak_abs_voltage'], '.2f', 'V')}; rms V "
              f"{_num(m['rms_voltage'], '.2f', 'V')}")
        th, al, thd, ald = m["final_state"]
        print(f"  final state theta {th:.3f}, alpha {al:.3f}, theta' {thd:.3f}, alpha' {ald:.3f}")
        for path in (args.output, args.plot, args.animate):
            if path:
                print(f"  wrote {path}")
    return 0
