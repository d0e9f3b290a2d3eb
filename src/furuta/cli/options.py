"""The option groups the subcommands share: the plant, the controller (its flags generated from
the gain declarations, :data:`furuta.control.registry.GAINS`), the controller's own preset and a
gain set; the values are checked and turned into objects by :mod:`furuta.cli.build`."""

from __future__ import annotations

import argparse
import os

from furuta.cli.parsing import CLIError, finite_number, name_value, positive_count, positive_number
from furuta.constants import ARM_LIMIT_DEG, DEFAULT_RATE
from furuta.control.gainset import NAMED as NAMED_GAIN_SETS
from furuta.control.registry import CONTROLLERS, GAINS
from furuta.plant.dynamics import PLANTS
from furuta.plant.params import FILE_PREFIX, ParameterError, load_preset_file


class PresetFileAction(argparse.Action):
    """``--preset-file FILE`` (``--controller-preset-file FILE``): read (and checked) at once;
    it then stands for ``--preset`` (``--controller-preset``) as ``file:PATH``, so that it
    travels by name (sweep definitions, worker processes)."""

    def __call__(self, parser, namespace, value, option_string=None):
        try:
            load_preset_file(value)
        except ParameterError as exc:
            raise CLIError(str(exc)) from None
        setattr(namespace, self.dest.removesuffix("_file"), FILE_PREFIX + os.path.abspath(value))


def add_preset_file_option(g) -> None:
    """``--preset-file FILE`` (a preset file written by ``furuta identify``)."""
    g.add_argument("--preset-file", action=PresetFileAction, metavar="FILE",
                   help="parameters from a preset file (furuta identify writes "
                        "DIR/identified.json); replaces --preset")


def add_controller_preset_options(g) -> None:
    """``--controller-preset P`` and ``--controller-preset-file F``: the parameters the
    controller is designed on, when they are not the plant's."""
    g.add_argument("--controller-preset", metavar="PRESET",
                   help="design the controller (its feedback linearization, LQR and model-"
                        "derived gains) on this preset, while the plant follows --preset, "
                        "--preset-file and --set (default: the plant's preset and --set)")
    g.add_argument("--controller-preset-file", action=PresetFileAction, metavar="FILE",
                   help="the same from a preset file (furuta identify writes one)")


def add_gains_option(g, *, many: bool = False) -> None:
    """``--gains FILE|NAME``: a gain set (``furuta tune`` writes DIR/gains.json; named sets in
    :data:`furuta.control.gainset.NAMED`)."""
    names = ", ".join(NAMED_GAIN_SETS)
    if many:
        g.add_argument("--gains", action="append", default=[], metavar="FILE",
                       help="add the controller of a gain set (a gains.json of furuta tune, or "
                            f"{names}) to the table (repeatable)")
    else:
        g.add_argument("--gains", metavar="FILE",
                       help="a gain set: a gains.json written by furuta tune, or one of "
                            f"{names}; its controller and gains enter as if given as flags "
                            "(a gain also given as a flag is an error)")


def add_plant_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("plant")
    g.add_argument("--plant", default="paper", help=f"plant model: {', '.join(PLANTS)} "
                   "(default paper = eq. 1)")
    g.add_argument("--preset", default="qube-servo-2", help="parameter preset (furuta presets)")
    add_preset_file_option(g)
    g.add_argument("--set", dest="sets", action="append", default=[], type=name_value,
                   metavar="NAME=VALUE", help="override a plant parameter (repeatable)")
    g.add_argument("--v-max", type=positive_number, help="voltage limit [V] (default 10)")
    g.add_argument("--fidelity", default="ideal",
                   help="hardware-realism preset: ideal (default, the paper's model), "
                        "realistic or qube-python (docs/hardware-realism.md)")
    g.add_argument("--rate", type=positive_number, default=None,
                   help=f"sample rate [Hz] (default {DEFAULT_RATE:g}, or the fidelity preset's "
                        "own rate)")
    g.add_argument("--substeps", type=positive_count, default=1, help="RK4 steps per sample")


def add_controller_options(p: argparse.ArgumentParser, default: str = "tecs+lqr",
                           extra: tuple[str, ...] = ()) -> None:
    """The controller group: ``--controller`` (the registry's controllers and the command's
    ``extra`` ones), one flag per documented gain (generated from
    :data:`~furuta.control.registry.GAINS`), and the options that are not single gains."""
    g = p.add_argument_group("controller")
    g.add_argument("--controller", default=default,
                   help=f"{', '.join((*CONTROLLERS, *extra))} (default %(default)s)")
    for key, (owner, info) in GAINS.items():
        if info.cli:
            g.add_argument(info.flag, dest=key, type=finite_number,
                           help=f"{info.doc} [{info.unit}] (default {info.default:g}; "
                                f"{owner.__name__})")
    g.add_argument("--no-arm-limit", action="store_true",
                   help=f"disable the {ARM_LIMIT_DEG:g} deg safety stop")
    g.add_argument("--arm-limit", type=positive_number, help="safety stop at |theta| > DEG")
    g.add_argument("--kick", nargs=2, type=finite_number, metavar=("VOLTS", "SECONDS"),
                   help="start-up voltage kick")
    g.add_argument("--lqr-q", nargs=4, type=finite_number, metavar="Q", help="LQR diag(Q)")
    g.add_argument("--policy", metavar="FILE",
                   help="policy, policy+lqr: the policy file to run (default: the shipped "
                        "policy; docs/learning.md)")
    g.add_argument("--controller-plant", default="paper",
                   help="model the controller is designed on (default paper = eq. 1)")
    g.add_argument("--compensate-damping", action="store_true",
                   help="let the feedback linearization cancel the nominal damping")
    g.add_argument("--fl-dp", type=finite_number, metavar="DP",
                   help="the robust TECS variant: the feedback linearization 'compensates' a "
                        "pendulum damping DP [N m s/rad] (implies --compensate-damping; "
                        "1.5e-3 with --kappa -2 --k-theta 65 --catch 0.4, docs/robustness.md)")
    add_gains_option(g)
    add_controller_preset_options(g)
