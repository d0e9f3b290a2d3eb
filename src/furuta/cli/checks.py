"""The checks a subcommand runs before it computes anything (docs/cli.md).

* which options the command line gave, so that a conflict can name them: every option action
  of the parser records its uses on the namespace (:func:`track_options`, :func:`given`);
* an option that takes one value given twice with different values (:func:`check_repeats`);
* conflicts between the controller options: a gain flag the chosen controller does not read,
  two flags that set the same value, a gain given both by a gain set (``--gains``) and as a
  flag (:func:`check_controller_options`; the parameters' in
  :func:`furuta.cli.build.param_changes`);
* the initial state against its documented bounds (:func:`initial_state`);
* the size of the work, counted in exact integers against a documented bound that ``--yes``
  lifts (:func:`check_work`), and the memory a trajectory needs (:func:`check_memory`).

Nothing here computes a run or writes a file.
"""

from __future__ import annotations

from furuta._inputs import (  # noqa: F401  (re-exported: the subcommands import them here)
    BATCH_LIMIT,
    BATCH_SPEED,
    ENGINE_SAMPLE_COST,
    SINGLE_RUN_LIMIT,
    SINGLE_RUN_SPEED,
    WorkError,
    fmt_count,
    fmt_seconds,
    run_steps,
)
from furuta._inputs import check_run_work as _check_run_work
from furuta._inputs import check_work as _check_work
from furuta._inputs import ratio as _ratio
from furuta.cli.common import CLIError, given
from furuta.cli.parsing import (  # noqa: F401  (re-exported: the subcommands import them here)
    check_repeats,
    option_used,
    track_options,
)
from furuta.constants import ARM_LIMIT_DEG
from furuta.control.external import POLICY
from furuta.control.gainset import GainSetError, load_gain_set
from furuta.control.registry import (
    CONTROLLERS,
    GAINS,
    effective_gains,
    reads_damping,
    reads_model,
    voltage_problem,
)
from furuta.sim.metrics import check_initial_state
from furuta.studies.sweep.validate import sample_count

# the work bound and its figures live with the library's checks (furuta._inputs): the same
# bound in every command and in the library

#: bytes per stored sample of a simulated trajectory (t, 4 states, voltage, mode)
SAMPLE_BYTES = 56
#: the most samples of a real-time run: its log is kept in memory (about 300 bytes a sample)
REALTIME_MAX_SAMPLES = 10**7

# ---- the controller's options -----------------------------------------------------------------
def no_effect(flag: str, name: str, args=None) -> CLIError:
    """``flag`` is not read by controller ``name``; when the controller is the command's
    default (no ``--controller``), say so and name the paper's law."""
    hint = ""
    if (args is not None and not given(args, "controller")
            and not hasattr(args, GAIN_SET_KEYS) and name != "tecs+lqr"):
        hint = " (the default controller; --controller tecs+lqr is the paper's law (25))"
    return CLIError(f"{flag} has no effect on --controller {name}{hint}: leave it out, or "
                    "choose a controller that uses it")


#: where :func:`apply_gain_set` records the keys that a gain set gave
GAIN_SET_KEYS = "_furuta_gain_set_keys"


def gain_set_flag(args, key: str) -> str | None:
    """``--gains SPEC`` if the gain set of the command line gave ``key``, else None."""
    return f"--gains {args.gains}" if key in getattr(args, GAIN_SET_KEYS, ()) else None


def apply_gain_set(args) -> None:
    """``--gains FILE|NAME``: the set's controller and gains enter the options as if they had
    been typed as flags.  A gain also given as a flag, or another ``--controller``, is an
    error (docs/cli.md, "Conflicts are errors"); a bad file is one line."""
    spec = getattr(args, "gains", None)
    if not isinstance(spec, str) or hasattr(args, GAIN_SET_KEYS):
        return
    try:
        gs = load_gain_set(spec)
    except GainSetError as exc:
        raise CLIError(str(exc)) from None
    if given(args, "controller") and args.controller != gs.controller:
        raise CLIError(f"--controller {args.controller} and --gains {spec} (a gain set of "
                       f"{gs.controller}) both choose the controller: give one")
    args.controller = gs.controller
    for key, value in gs.gains.items():
        if getattr(args, key, None) is not None:
            flag = "--fl-dp" if key == "fl_dp" else GAINS[key][1].flag
            raise CLIError(f"{flag} and --gains {spec} both set {key}: give one")
        setattr(args, key, value)
    setattr(args, GAIN_SET_KEYS, frozenset(gs.gains))


def check_controller_options(args) -> None:
    """Refuse an unknown controller, a flag that the chosen controller ignores, and two flags
    that set the same thing (``--arm-limit`` with ``--no-arm-limit``); a gain set
    (``--gains``) enters first (:func:`apply_gain_set`)."""
    apply_gain_set(args)
    name = args.controller
    if name not in CONTROLLERS:
        raise CLIError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}")
    used = effective_gains(name)
    for key, (_, info) in GAINS.items():
        if info.cli and getattr(args, key, None) is not None and key not in used:
            from_set = gain_set_flag(args, key)
            raise no_effect(f"{key} of {from_set}" if from_set else info.flag, name, args)
    if getattr(args, "no_arm_limit", False) and getattr(args, "arm_limit", None) is not None:
        raise CLIError("--arm-limit and --no-arm-limit both set the arm limit: give one "
                       f"(--arm-limit DEG, or --no-arm-limit for none; default "
                       f"{ARM_LIMIT_DEG:g} deg)")
    if given(args, "kick") and "kick_voltage" not in used:
        raise no_effect("--kick", name, args)
    if getattr(args, "lqr_q", None) is not None and "lqr_r" not in used:
        raise no_effect("--lqr-q", name, args)
    if getattr(args, "policy", None) is not None and name.partition("+")[0] != POLICY:
        raise no_effect("--policy", name, args)
    if not reads_model(name):
        for dest, flag in (("compensate_damping", "--compensate-damping"), ("fl_dp", "--fl-dp"),
                           ("controller_plant", "--controller-plant"),
                           ("controller_preset", "--controller-preset"),
                           ("controller_preset_file", "--controller-preset-file")):
            if given(args, dest):
                raise no_effect(flag, name, args)
            if dest == "fl_dp" and gain_set_flag(args, dest):
                raise no_effect(f"fl_dp of {gain_set_flag(args, dest)}", name)
    elif not reads_damping(name):  # the damping options change the linearization and the LQR
        for dest, flag in (("compensate_damping", "--compensate-damping"), ("fl_dp", "--fl-dp")):
            from_set = gain_set_flag(args, dest) if dest == "fl_dp" else None
            if given(args, dest) or from_set:
                raise CLIError(f"{f'fl_dp of {from_set}' if from_set else flag} has no effect on "
                               f"--controller {name}: it sets the damping that a feedback "
                               f"linearization cancels, and {name} has none (tecs, astrom and "
                               "tecs-energy have one)")


#: the sensor settings that draw random numbers (the only users of a run's seed)
RANDOM_SENSORS = ("noise_theta", "noise_alpha", "jitter")


def draws_noise(sensors) -> bool:
    """Whether a run with these sensors draws random numbers (noise or sample-time jitter)."""
    return any(getattr(sensors, name) > 0.0 for name in RANDOM_SENSORS)


def seed_has_no_effect(what: str, why: str) -> str:
    """The warning for a ``--seed`` that nothing in the ``what`` (run, sweep) reads."""
    return f"--seed has no effect: nothing in this {what} is random ({why})"


def check_voltages(gains: dict, v_max: float) -> None:
    """Refuse a voltage gain (``--voltage``, ``--kick``) beyond the voltage limit: the
    amplifier would saturate it without a word."""
    for key, value in gains.items():
        flag = "--kick" if key == "kick_voltage" else GAINS[key][1].flag if key in GAINS else key
        problem = voltage_problem(f"{flag} ", key, value, v_max)
        if problem:
            raise CLIError(problem)


def initial_state(args) -> list[float]:
    """``--x0`` or ``--alpha0`` (not both) as the initial state, checked against the bounds of
    :func:`furuta.sim.metrics.check_initial_state`; default ``[0, 0.1, 0, 0]``."""
    if args.x0 is not None and args.alpha0 is not None:
        raise CLIError("--x0 and --alpha0 both set the initial pendulum angle: give either "
                       "--x0 or --alpha0, not both")
    x0 = list(args.x0) if args.x0 is not None else [
        0.0, 0.1 if args.alpha0 is None else args.alpha0, 0.0, 0.0]
    try:
        check_initial_state(x0)
    except ValueError as exc:
        raise CLIError(f"{'--x0' if args.x0 is not None else '--alpha0'}: {exc}") from None
    return x0


# ---- the size of the work ---------------------------------------------------------------------
def samples_of(t_final: float, rate: float) -> int:
    """Hold intervals of a run of ``t_final`` seconds at ``rate`` Hz, as every engine counts
    them (an exact integer, also where the product overflows a float)."""
    return sample_count(t_final, rate)


def check_samples(t_final: float, rate: float, what: str = "") -> int:
    """The run's number of hold intervals; at least one."""
    n = samples_of(t_final, rate)
    if n < 1:
        raise CLIError(f"--t-final {t_final:g} s is shorter than one sample period at "
                       f"{rate:g} Hz{what}")
    return n


def check_work(steps: int, yes: bool, *, limit: int, speed: float, detail: str) -> None:
    """Refuse ``steps`` RK4 steps (an exact integer) above ``limit`` unless ``yes``
    (:func:`furuta._inputs.check_work`, as one :class:`CLIError` line)."""
    try:
        _check_work(steps, yes, limit=limit, speed=speed, detail=detail)
    except WorkError as exc:
        raise CLIError(str(exc)) from None


def check_run_work(runs: int, steps_per_run: int, yes: bool, detail: str = "",
                   total: int | None = None) -> int:
    """The one work bound (:func:`furuta._inputs.check_run_work`): each run at most
    :data:`SINGLE_RUN_LIMIT` steps, all runs at most :data:`BATCH_LIMIT`, unless ``--yes``."""
    try:
        return _check_run_work(runs, steps_per_run, yes, detail=detail, total=total)
    except WorkError as exc:
        raise CLIError(str(exc)) from None


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_memory(nbytes: int, what: str, fix: str) -> None:
    """Refuse work whose arrays would not fit in the available memory (even with --yes)."""
    free = available_memory()
    if free is not None and nbytes > free:
        raise CLIError(f"{what} needs {_ratio(nbytes, 2**30):.3g} GiB, more than the "
                       f"{free / 2**30:.3g} GiB of memory available: {fix}")
