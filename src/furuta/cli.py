"""The ``furuta`` command line.  Every error is one line on stderr and exit code 2."""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
import warnings

from . import __version__

EXIT_USAGE = 2


class CLIError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, no usage dump
        raise CLIError(f"{self.prog}: {message}")


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def _positive(text: str) -> float:
    v = _number(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return v


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1: {text!r}")
    return v


def _assignment(text: str) -> tuple[str, float]:
    name, eq, value = text.partition("=")
    if not eq or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    return name.strip(), _number(value)


def check_output_path(path: str, suffixes: tuple[str, ...], what: str) -> str:
    """Refuse an output path that has the wrong suffix or cannot be written, before any work."""
    if not path.lower().endswith(suffixes):
        raise CLIError(f"{what} must end in {' or '.join(suffixes)}: {path}")
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise CLIError(f"cannot write {what} {path}: folder {d} does not exist")
    if not os.access(d, os.W_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise CLIError(f"cannot write {what} {path}: permission denied")
    if os.path.isdir(path):
        raise CLIError(f"cannot write {what} {path}: it is a folder")
    return path


# ---- shared option groups ------------------------------------------------------------------------
def add_plant_options(p: argparse.ArgumentParser) -> None:
    from .model import PLANTS

    g = p.add_argument_group("plant")
    g.add_argument("--plant", default="paper", help=f"plant model: {', '.join(PLANTS)} "
                   "(default paper = eq. 1)")
    g.add_argument("--preset", default="qube-servo-2", help="parameter preset (furuta presets)")
    g.add_argument("--set", dest="sets", action="append", default=[], type=_assignment,
                   metavar="NAME=VALUE", help="override a plant parameter (repeatable)")
    g.add_argument("--v-max", type=_positive, help="voltage limit [V] (default 10)")
    g.add_argument("--fidelity", default="ideal",
                   help="hardware-realism preset: ideal (default, the paper's model), "
                        "realistic or qube-python (docs/hardware-realism.md)")
    g.add_argument("--rate", type=_positive, default=None,
                   help="sample rate [Hz] (default 1000, or the fidelity preset's own rate)")
    g.add_argument("--substeps", type=_count, default=1, help="RK4 steps per sample")


def add_controller_options(p: argparse.ArgumentParser, default: str = "tecs+lqr") -> None:
    g = p.add_argument_group("controller")
    g.add_argument("--controller", default=default, help="none, tecs, tecs+lqr, astrom, "
                   "astrom+lqr, quanser, quanser+lqr, lqr (default %(default)s)")
    g.add_argument("--voltage", type=_number, help="constant voltage for --controller none")
    g.add_argument("--kappa", type=_number,
                   help="kappa exactly as printed in eq. (25) (default -1.5: the sign that "
                        "swings up on eq. 1)")
    g.add_argument("--k-theta", type=_number, help="arm-rate gain k_theta of eq. (25)")
    g.add_argument("--catch", type=_positive, help="hand over to LQR at |alpha - pi| < RAD")
    g.add_argument("--release", type=_number,
                   help="fall back to swing-up when |alpha - pi| > RAD (0 = never)")
    g.add_argument("--no-arm-limit", action="store_true", help="disable the 135 deg safety stop")
    g.add_argument("--arm-limit", type=_positive, help="safety stop at |theta| > DEG")
    g.add_argument("--kick", nargs=2, type=_number, metavar=("VOLTS", "SECONDS"),
                   help="start-up voltage kick")
    g.add_argument("--af-k", type=_number, help="Astrom-Furuta energy gain k [m/s^2]")
    g.add_argument("--af-n", type=_number, help="Astrom-Furuta saturation n [g]")
    g.add_argument("--af-kp", type=_number, help="Astrom-Furuta arm angle gain [m/s^2/rad]")
    g.add_argument("--af-kd", type=_number, help="Astrom-Furuta arm rate gain [m/s^2 s/rad]")
    g.add_argument("--q-ke", type=_number, help="Quanser energy gain ke [(m/s^2)/J]")
    g.add_argument("--q-umax", type=_number, help="Quanser acceleration limit [m/s^2]")
    g.add_argument("--q-er", type=_number, help="Quanser reference energy / upright energy")
    g.add_argument("--q-kp", type=_number, help="Quanser arm angle gain [m/s^2/rad]")
    g.add_argument("--q-kd", type=_number, help="Quanser arm rate gain [m/s^2 s/rad]")
    g.add_argument("--lqr-q", nargs=4, type=_number, metavar="Q", help="LQR diag(Q)")
    g.add_argument("--lqr-r", type=_positive, help="LQR R")
    g.add_argument("--controller-plant", default="paper",
                   help="model the controller is designed on (default paper = eq. 1)")
    g.add_argument("--compensate-damping", action="store_true",
                   help="let the feedback linearization cancel the nominal damping")
    g.add_argument("--fl-dp", type=_number, metavar="DP",
                   help="the robust TECS variant: the feedback linearization 'compensates' a "
                        "pendulum damping DP [N m s/rad] (implies --compensate-damping; "
                        "1.5e-3 with --kappa -2 --k-theta 65 --catch 0.4, docs/robustness.md)")


def resolve_params(args):
    """Preset, fidelity, ``--set`` and ``--v-max`` -> (plant Params, sensors, nominal Params)."""
    from .params import ParameterError, get_preset
    from .realism import apply_fidelity

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            nominal = get_preset(args.preset)
            changes = dict(args.sets)
            if args.v_max is not None:
                changes["v_max"] = args.v_max
            nominal = nominal.with_(**changes)
            # --set values win over the fidelity preset's realism values
            params, sensors = apply_fidelity(nominal, args.fidelity, **changes)
        for w in caught:
            print(f"furuta: warning: {w.message}", file=sys.stderr)
    except (ParameterError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    return params, sensors, nominal


def effective_rate(args) -> float:
    """``--rate``, else the fidelity preset's own rate (qube-python: 500 Hz), else 1 kHz."""
    if args.rate is not None:
        return args.rate
    from .realism import FIDELITY, fidelity_rate

    if args.fidelity not in FIDELITY:
        raise CLIError(f"unknown fidelity {args.fidelity!r}; choose from {', '.join(FIDELITY)}")
    return fidelity_rate(args.fidelity) or 1000.0


def controller_gains(args) -> dict:
    gains = {"voltage": args.voltage, "kappa": args.kappa, "k_theta": args.k_theta,
             "catch": args.catch, "release": args.release, "af_k": args.af_k,
             "af_n": args.af_n, "af_kp": args.af_kp, "af_kd": args.af_kd, "q_ke": args.q_ke,
             "q_umax": args.q_umax, "q_er": args.q_er, "q_kp": args.q_kp, "q_kd": args.q_kd,
             "lqr_r": args.lqr_r}
    if args.no_arm_limit:
        gains["arm_limit"] = 0.0
    elif args.arm_limit is not None:
        gains["arm_limit"] = math.radians(args.arm_limit)
    if args.kick is not None:
        gains["kick_voltage"], gains["kick_time"] = args.kick
        if args.kick[1] < 0:
            raise CLIError("--kick duration must be >= 0")
    if args.lqr_q is not None:
        gains["lqr_q"] = tuple(args.lqr_q)
    return gains


def controller_nominal(args, nominal):
    """The controller's own parameters and whether its linearization cancels their damping."""
    from .controllers import ControllerError, fl_dp_params

    try:
        return fl_dp_params(nominal, getattr(args, "fl_dp", None), args.compensate_damping)
    except ControllerError as exc:
        raise CLIError(str(exc)) from None


def build_from_args(args, nominal):
    """The controller and its model array from the parsed options."""
    from .controllers import ControllerError, controller_model
    from .model import plant_array
    from .registry import build_controller

    model_params, compensate = controller_nominal(args, nominal)
    try:
        pm = controller_model(plant_array(model_params, args.controller_plant), compensate)
        return build_controller(args.controller, pm, **controller_gains(args)), pm
    except (ControllerError, ValueError) as exc:
        raise CLIError(str(exc)) from None


# ---- subcommands ------------------------------------------------------------------------------
def cmd_simulate(args) -> int:
    from .model import PLANTS
    from .simulate import SimulationError, simulate

    if args.plant not in PLANTS:
        raise CLIError(f"unknown plant {args.plant!r}; choose from {', '.join(PLANTS)}")
    if args.output:
        check_output_path(args.output, (".csv", ".npz"), "--output")
    if args.plot:
        check_output_path(args.plot, (".png", ".svg", ".pdf"), "--plot")
    if args.animate:
        check_output_path(args.animate, (".gif", ".mp4"), "--animate")
    params, sensors, nominal = resolve_params(args)
    controller, _ = build_from_args(args, nominal)
    model_params, compensate = controller_nominal(args, nominal)
    if args.x0 is not None and args.alpha0 is not None:
        raise CLIError("give either --x0 or --alpha0, not both")
    x0 = args.x0 if args.x0 is not None else [0.0, 0.1 if args.alpha0 is None else args.alpha0,
                                                 0.0, 0.0]
    try:
        res = simulate(params=params, plant=args.plant, controller=controller,
                       controller_params=model_params, controller_plant=args.controller_plant,
                       compensate_damping=compensate, x0=x0,
                       t_final=args.t_final, rate=effective_rate(args), substeps=args.substeps,
                       sensors=sensors, seed=args.seed, engine=args.engine)
    except (SimulationError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    res.settings["controller_name"] = args.controller
    written: list[str] = []
    try:  # each file is written atomically; on a failure the others of this run are removed
        if args.output:
            res.save(args.output)
            written.append(args.output)
        if args.plot:
            from .plotting import plot_result, save_figure

            save_figure(plot_result(res, title=f"{args.controller} on {args.plant} "
                                    f"({args.preset})"), args.plot)
            written.append(args.plot)
        if args.animate:
            from .animation import animate

            animate(res, args.animate, progress=not args.json)
            written.append(args.animate)
    except OSError as exc:
        for path in written:
            with contextlib.suppress(OSError):
                os.unlink(path)
        raise CLIError(f"cannot write {exc.filename or 'output'}: "
                       f"{exc.strerror or exc}") from None
    if args.json:
        print(json.dumps({**res.metrics, "controller": args.controller, "plant": args.plant,
                          "preset": args.preset}))
    else:
        m = res.metrics
        caught = "never" if m["caught_at"] is None else f"{m['caught_at']:.3f} s"
        print(f"{args.controller} on the {args.plant} plant ({args.preset}, {args.fidelity}), "
              f"{args.t_final:g} s at {effective_rate(args):g} Hz")
        print(f"  status {m['status']}; caught {caught}; balanced {m['balanced']}; "
              f"swings {m['swings']}")
        print(f"  max|theta| {m['max_abs_theta']:.3f} rad; peak|V| {m['peak_abs_voltage']:.2f} V;"
              f" rms V {m['rms_voltage']:.2f} V")
        th, al, thd, ald = m["final_state"]
        print(f"  final state theta {th:.3f}, alpha {al:.3f}, theta' {thd:.3f}, alpha' {ald:.3f}")
        for path in (args.output, args.plot, args.animate):
            if path:
                print(f"  wrote {path}")
    return 0


def cmd_presets(args) -> int:
    from .params import FIELDS, PRESETS, field_info, get_preset

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        values = {name: get_preset(name) for name in PRESETS}
    if args.json:
        print(json.dumps({n: {"description": PRESETS[n][0], "params": v.as_dict()}
                          for n, v in values.items()}))
        return 0
    info = {f["name"]: f for f in field_info()}
    names = list(PRESETS)
    for n in names:
        print(f"{n}: {PRESETS[n][0]}")
    print()
    print(f"{'param':<10}{'unit':<11}" + "".join(f"{n:>18}" for n in names))
    for f in FIELDS:
        print(f"{f:<10}{info[f]['unit']:<11}"
              + "".join(f"{getattr(values[n], f):>18.6g}" for n in names))
    return 0


def cmd_lqr(args) -> int:
    import numpy as np

    from .controllers import LQR, ControllerError
    from .model import PLANTS, linearize, plant_array

    if args.plant not in PLANTS:
        raise CLIError(f"unknown plant {args.plant!r}; choose from {', '.join(PLANTS)}")
    _, _, nominal = resolve_params(args)
    p = plant_array(nominal, args.plant)
    try:
        lqr = LQR.design(p, Q=tuple(args.lqr_q) if args.lqr_q else (5.0, 1.0, 1.0, 1.0),
                         R=args.lqr_r or 1.0)
    except ControllerError as exc:
        raise CLIError(str(exc)) from None
    A, B = linearize(p, [0.0, np.pi, 0.0, 0.0])
    out = {"plant": args.plant, "preset": args.preset, "Q": list(lqr.Q), "R": lqr.R,
           "K": list(lqr.K), "A": A.tolist(), "B": B.ravel().tolist(),
           "closed_loop_eigenvalues": [[e.real, e.imag] for e in lqr.eigenvalues]}
    if args.json:
        print(json.dumps(out))
        return 0
    np.set_printoptions(precision=4, suppress=True)
    print(f"LQR about upright on the {args.plant} plant ({args.preset}); state "
          "[theta, alpha - pi, theta', alpha'], input V")
    print(f"A =\n{A}\nB = {B.ravel()}")
    print(f"Q = diag({', '.join(f'{q:g}' for q in lqr.Q)}), R = {lqr.R:g}")
    print("K = [" + ", ".join(f"{k:.4f}" for k in lqr.K) + "]   (V = -K x)")
    print("closed-loop eigenvalues: " + ", ".join(
        f"{e.real:.3f}{e.imag:+.3f}j" for e in lqr.eigenvalues))
    return 0


def cmd_bench(args) -> int:
    from .bench import run_bench

    res = run_bench(quick=args.quick, batch=not args.no_batch, progress=not args.json)
    if args.json:
        print(json.dumps(res))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="furuta", description="Furuta pendulum (QUBE-Servo) simulation, "
                     "TECS and energy swing-up, LQR balance.")
    parser.add_argument("--version", action="version", version=f"furuta {__version__}")
    sub = parser.add_subparsers(dest="command", parser_class=_Parser)

    p = sub.add_parser("simulate", help="simulate one closed-loop run")
    add_plant_options(p)
    add_controller_options(p)
    g = p.add_argument_group("run")
    g.add_argument("--x0", nargs=4, type=_number, metavar=("TH", "AL", "THD", "ALD"),
                   help="initial state [rad, rad, rad/s, rad/s]")
    g.add_argument("--alpha0", type=_number, help="initial pendulum angle (x0 = [0, RAD, 0, 0];"
                   " default 0.1)")
    g.add_argument("--t-final", type=_positive, default=15.0, help="duration [s]")
    g.add_argument("--engine", default="compiled", choices=("compiled", "python", "scipy"),
                   help="simulation engine")
    g.add_argument("--seed", type=int, default=0, help="noise seed")
    g.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    g.add_argument("--output", help="write the trajectory to FILE.csv or FILE.npz")
    g.add_argument("--plot", help="write a plot to FILE.png (or .svg/.pdf)")
    g.add_argument("--animate", help="write an animation to FILE.gif or FILE.mp4")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("presets", help="list the parameter presets with their values")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("lqr", help="design the balance LQR and print K and the eigenvalues")
    add_plant_options(p)
    p.add_argument("--lqr-q", nargs=4, type=_number, metavar="Q", help="diag(Q)")
    p.add_argument("--lqr-r", type=_positive, help="R")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_lqr)

    p = sub.add_parser("bench", help="measure simulation speed")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quick", action="store_true", help="fewer repetitions")
    p.add_argument("--no-batch", action="store_true", help="skip the batch benchmark")
    p.set_defaults(func=cmd_bench)

    for register in _plugins():
        register(sub)
    return parser


def _plugins():
    """Subcommands defined in other modules (reproduce, sweep, ...), if present."""
    import importlib

    out = []
    for mod in ("furuta.reproduce.cli", "furuta.sweep", "furuta.robustness"):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("furuta"):
                continue
            raise
        out.append(m.register_cli)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            parser.print_help()
            return EXIT_USAGE
        return int(args.func(args) or 0)
    except CLIError as exc:
        msg = str(exc)
        print(msg if msg.startswith("furuta") else f"furuta: error: {msg}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("furuta: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
