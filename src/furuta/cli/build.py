"""From parsed options to the run's objects: the plant's parameters and sensors, the sample
rate, the controller's gains, the parameters it is designed on, and the controller itself (the
options are declared in :mod:`furuta.cli.options`).  Every failure is one :class:`CLIError`."""

from __future__ import annotations

import math

from furuta.cli.parsing import CLIError, given
from furuta.constants import DEFAULT_RATE
from furuta.control.external import POLICY, shipped_policy
from furuta.control.feedback_linearization import controller_model, fl_dp_params
from furuta.control.gains import ControllerError
from furuta.control.policy import load_policy
from furuta.control.registry import GAINS, build_controller, is_python
from furuta.plant.dynamics import UnknownPlantError, check_plant, plant_array
from furuta.plant.params import ParameterError, get_preset
from furuta.sim.fidelity import FIDELITY, fidelity_rate, preset_with_fidelity


def param_changes(args) -> dict[str, float]:
    """``--set`` and ``--v-max`` as one dict of parameter changes; a parameter set twice to
    different values, or ``v_max`` set by both, is an error."""
    changes: dict[str, float] = {}
    for name, value in args.sets:
        if name in changes and changes[name] != value:
            raise CLIError(f"--set {name} is given twice ({changes[name]:g} and {value:g}): "
                           "give it once")
        changes[name] = value
    if getattr(args, "v_max", None) is not None:
        if "v_max" in changes:
            raise CLIError("--set v_max and --v-max both set the voltage limit: give one")
        changes["v_max"] = args.v_max
    return changes


def policy_fidelity(args) -> None:
    """A learned policy (``--controller policy``, ``policy+lqr``) runs through the sensors it
    was trained with unless ``--fidelity`` says otherwise: its file's fidelity becomes the
    run's default (``realistic`` for the shipped policies)."""
    name = getattr(args, "controller", None)
    if not isinstance(name, str) or name.partition("+")[0] != POLICY or given(args, "fidelity"):
        return
    path = getattr(args, "policy", None) or shipped_policy(name.endswith("+lqr"))
    try:
        fidelity = load_policy(path).record.get("fidelity")
    except (OSError, ValueError) as exc:
        raise CLIError(f"--policy {path}: {exc}") from None
    if fidelity in FIDELITY:
        args.fidelity = fidelity


def resolve_params(args):
    """Preset, fidelity, ``--set`` and ``--v-max`` -> (plant Params, sensors, nominal Params).
    A parameter's warnings (the thin-rod check) go through :mod:`warnings`; the command line
    prints each as one line once the command's checks have passed."""
    policy_fidelity(args)
    changes = param_changes(args)
    if given(args, "preset") and given(args, "preset_file"):
        raise CLIError("--preset and --preset-file both choose the parameters: give one")
    try:
        params, sensors, nominal = preset_with_fidelity(args.preset, args.fidelity, changes)
    except (ParameterError, ValueError) as exc:
        raise CLIError(str(exc)) from None
    except ArithmeticError as exc:  # e.g. Mp Lp^2 underflowing to 0 in the thin-rod check
        values = ", ".join(f"{k}={v:g}" for k, v in changes.items())
        raise CLIError(f"the parameters {values} are out of range ({exc})") from None
    return params, sensors, nominal


def effective_rate(args) -> float:
    """``--rate``, else the fidelity preset's own rate (qube-python: 500 Hz), else
    :data:`~furuta.constants.DEFAULT_RATE`."""
    if args.rate is not None:
        return args.rate
    if args.fidelity not in FIDELITY:
        raise CLIError(f"unknown fidelity {args.fidelity!r}; choose from {', '.join(FIDELITY)}")
    return fidelity_rate(args.fidelity) or DEFAULT_RATE


def controller_gains(args) -> dict:
    """The gains given on the command line, by key (``None``: not given)."""
    gains = {key: getattr(args, key) for key, (_, info) in GAINS.items() if info.cli}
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


def controller_preset(args) -> str | None:
    """``--controller-preset`` or ``--controller-preset-file`` (as ``file:PATH``), or None;
    both given is an error."""
    if given(args, "controller_preset") and given(args, "controller_preset_file"):
        raise CLIError("--controller-preset and --controller-preset-file both choose the "
                       "controller's parameters: give one")
    name = getattr(args, "controller_preset", None)
    if name is not None:
        try:
            get_preset(name)
        except ParameterError as exc:
            raise CLIError(f"--controller-preset: {exc}") from None
    return name


def design_params(args, nominal):
    """The parameters the controller is designed on: ``--controller-preset`` (without the
    plant's ``--set`` changes), else the plant's nominal parameters."""
    name = controller_preset(args)
    return nominal if name is None else get_preset(name)


def controller_nominal(args, nominal):
    """The controller's own parameters and whether its linearization cancels their damping."""
    try:
        return fl_dp_params(design_params(args, nominal), getattr(args, "fl_dp", None),
                            args.compensate_damping)
    except ControllerError as exc:
        raise CLIError(str(exc)) from None


def check_plant_option(kind: str, what: str = "plant") -> str:
    """``--plant`` / ``--controller-plant``: a known plant structure, else a one-line error."""
    try:
        return check_plant(kind, what)
    except UnknownPlantError as exc:
        raise CLIError(str(exc)) from None


def python_options(args) -> dict | None:
    """The options of a Python controller from the command line (``policy``: ``--policy``),
    None for a compiled law."""
    if not is_python(args.controller):
        return None
    if args.controller.partition("+")[0] == POLICY:
        return {"path": getattr(args, "policy", None)}
    return {}


def build_from_args(args, nominal):
    """The controller (carrying its model) from the parsed options, and the parameters and
    damping compensation its model was derived from: ``(controller, model_params,
    compensate)``.  The model is derived here, once per run."""
    model_params, compensate = controller_nominal(args, nominal)
    check_plant_option(args.controller_plant, "controller plant")
    try:
        pm = controller_model(plant_array(model_params, args.controller_plant), compensate)
        controller = build_controller(args.controller, pm, options=python_options(args),
                                      **controller_gains(args))
    except (ControllerError, ValueError, ArithmeticError) as exc:
        raise CLIError(str(exc) or type(exc).__name__) from None
    return controller, model_params, compensate
