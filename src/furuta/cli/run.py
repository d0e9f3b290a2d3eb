"""``furuta run``: a controller in real time on a QUBE-Servo 2 or 3, or on the virtual QUBE.

The controller, its gains and the plant model take the options of ``furuta simulate``; the run
is the real-time loop of :mod:`furuta.hardware.loop` (docs/hardware.md)."""

from __future__ import annotations

import math
from types import SimpleNamespace

from furuta.cli import COMMANDS
from furuta.cli.build import (
    build_from_args,
    check_plant_option,
    controller_nominal,
    resolve_params,
)
from furuta.cli.checks import check_controller_options, given
from furuta.cli.common import CLIError, finite_number, positive_number
from furuta.cli.hardware_common import (
    add_hardware_options,
    check_amplifier,
    check_outputs,
    check_rate,
    check_virtual_only,
    confirm,
    degrees,
    exit_code,
    open_qube,
    realtime_samples,
    report,
    signs,
    write_outputs,
)
from furuta.cli.options import add_controller_options, add_plant_options
from furuta.cli.tracking import TRAJ_LQR, check_tracking_options, plan_tracking
from furuta.constants import ARM_LIMIT_DEG, DEFAULT_CONTROLLER, TRACKING_MARGIN
from furuta.hardware import ControllerPolicy, HardwareError, Limits, Session, host_sensors
from furuta.hardware.loop import OVERSPEED, START_KICK
from furuta.sim.result import SimulationError
from furuta.sim.stepper import ClosedLoop

DEFAULT_RATE = 500.0
DEFAULT_T_FINAL = 20.0


def register(sub) -> None:
    p = sub.add_parser("run", help=COMMANDS["run"])
    add_hardware_options(p, confirm_help="do not ask for confirmation, and start even if the "
                                         "pendulum is not hanging at rest")
    add_plant_options(p)
    add_controller_options(p, default=DEFAULT_CONTROLLER)
    g = p.add_argument_group("run")
    g.add_argument("--t-final", type=positive_number, default=DEFAULT_T_FINAL,
                   help=f"duration [s] (default {DEFAULT_T_FINAL:g})")
    g.add_argument("--json", action="store_true", help="print the run's figures as one JSON "
                   "object")
    g.add_argument("--output", help="write the log to LOG.csv")
    g.add_argument("--plot", help="write a plot to FILE.png (or .svg/.pdf)")
    g.add_argument("--margin", type=finite_number, metavar="F",
                   help=f"{TRAJ_LQR}: the share of the voltage limit its swing-up is planned at "
                        f"(default {TRACKING_MARGIN:g}; docs/tracking.md)")
    p.set_defaults(func=cmd_run, validate=validate_run, fidelity="realistic",
                   rate=DEFAULT_RATE)
    for action in p._actions:  # this command's own defaults
        if action.dest == "rate":
            action.help = f"sample rate [Hz] (default {DEFAULT_RATE:g})"
        elif action.dest == "fidelity":
            action.help = ("the virtual QUBE's realism, and on any QUBE the velocity filters "
                           "(default realistic: 50 rad/s; qube-python: Quanser's Python "
                           "filters; ideal)")
        elif action.dest == "kick":
            action.help = (f"start-up kick (default {START_KICK[0]:g} V for {START_KICK[1]:g} s "
                           "for a swing-up: a QUBE hanging still needs it; 0 0 for none)")


def validate_run(args) -> SimpleNamespace:
    """Every input of ``furuta run``, checked without opening the QUBE."""
    check_virtual_only(args)
    check_rate(args)
    check_plant_option(args.plant)
    check_outputs(args)
    hardware = args.hardware != "virtual"
    if hardware and args.no_arm_limit:
        raise CLIError("the arm limit cannot be switched off on a real QUBE")
    if hardware and args.arm_limit is not None and args.arm_limit > ARM_LIMIT_DEG:
        raise CLIError(f"--arm-limit must be <= {ARM_LIMIT_DEG:g} deg on a real QUBE (its "
                       f"cable limit), got {args.arm_limit:g}")
    if hardware and given(args, "substeps"):
        raise CLIError("--substeps has no effect on a real QUBE (it sets the virtual one's "
                       "integration): leave it out")
    tracking = check_tracking_options(args)
    if not tracking:
        check_controller_options(args)
    balance_only = args.controller == "lqr"
    if args.kick is None and not balance_only and args.controller != "none" and not tracking:
        args.kick = list(START_KICK)  # the plan of traj+lqr starts from rest itself
    params, sensors, nominal = resolve_params(args)
    rate, n = float(args.rate), realtime_samples(args)
    if tracking:  # planned here, before the QUBE is opened
        controller = plan_tracking(args, controller_nominal(args, nominal)[0], rate, sensors)
    else:
        controller, _, _ = build_from_args(args, nominal)
    try:
        limits = Limits(v_max=params.v_max, arm_limit=controller.arm_limit,
                        overspeed=args.overspeed or OVERSPEED)
    except ValueError as exc:
        raise CLIError(str(exc)) from None
    check_amplifier(args, limits.v_max)
    sgn = signs(args)
    # the host applies no simulated amplifier dead band to a real amplifier
    host_params = params if not hardware else nominal.with_(deadband=0.0)
    try:
        cl = ClosedLoop(controller, params=host_params, plant=args.plant,
                        sensors=host_sensors(sensors), rate=rate, seed=args.seed, n_samples=n,
                        run_sensors=sensors)
    except (SimulationError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    return SimpleNamespace(params=params, sensors=sensors, limits=limits, signs=sgn, cl=cl,
                           rate=rate, n=n)


def cmd_run(args, plan: SimpleNamespace) -> int:
    hardware = args.hardware != "virtual"
    params, sensors, limits, sgn, cl = plan.params, plan.sensors, plan.limits, plan.signs, plan.cl
    rate, n = plan.rate, plan.n
    where = "the virtual QUBE" if not hardware else f"the {args.hardware} #{args.board_id}"
    arm = degrees(limits.arm_limit) if limits.arm_limit > 0 else "off"
    confirm(args, [
        f"furuta run: {args.controller} on {where}, {args.t_final:g} s at {rate:g} Hz.",
        f"  voltage up to +-{limits.v_max:g} V; arm limit +-{arm}; stop above "
        f"{limits.overspeed:g} rad/s of pendulum speed.",
        "  The pendulum must hang at rest now; the arm will move: keep hands and cables clear.",
        "  Ctrl-C stops the motor at any time."])
    # the controller first (it loads its compiled functions): nothing is opened before it is
    # ready, and from the opening on the QUBE is released on every way out
    policy = ControllerPolicy(cl)
    qube = open_qube(args, params, sensors)
    with qube, Session(qube, rate, limits=limits, signs=sgn,
                       priority=args.rt_priority) as session:
        try:
            session.start()
            if not args.yes:
                rest = session.rest()
                if not rest.at_rest:
                    raise CLIError(f"the pendulum is not hanging at rest ({rest.describe()}): "
                                   "let it settle and start again, or --yes to start anyway")
            log = _run(session, policy, n, args)
        except HardwareError as exc:
            raise CLIError(str(exc)) from None
    title = f"{args.controller} on {where} ({args.preset})"
    written = write_outputs(log, args, title)
    report(log, args, f"{args.controller} on {where}, {args.t_final:g} s at {rate:g} Hz",
           written, {"controller": args.controller, "hardware": args.hardware,
                     "preset": args.preset, "v_max": limits.v_max,
                     "arm_limit_deg": math.degrees(limits.arm_limit)})
    return exit_code(log)


def _run(session, policy, n, args):
    try:
        return session.run(policy, n, info={"hardware": args.hardware})
    except Exception as exc:  # the QUBE is already stopped; keep what was logged, then raise
        log = getattr(exc, "run_log", None)
        if log is not None and args.output:
            log.to_csv(args.output)
        raise
