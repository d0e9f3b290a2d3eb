"""``--controller traj+lqr`` on the command line (docs/tracking.md): the options it reads and
refuses, and its plan, made before the run (and, on a QUBE, before the card is opened)."""

from __future__ import annotations

import sys

from furuta.cli.checks import given, no_effect
from furuta.cli.common import CLIError
from furuta.constants import TRACKING_MARGIN
from furuta.control.registry import GAINS

#: the controller planned before the run
TRAJ_LQR = "traj+lqr"
#: the controller options that ``traj+lqr`` does not read (its gains are its plan's)
_NOT_TRACKING = (("arm_limit", "--arm-limit"), ("no_arm_limit", "--no-arm-limit"),
                 ("kick", "--kick"), ("lqr_q", "--lqr-q"), ("fl_dp", "--fl-dp"),
                 ("compensate_damping", "--compensate-damping"), ("gains", "--gains"),
                 ("controller_plant", "--controller-plant"), ("policy", "--policy"))


class PlanFailed(CLIError):
    """A plan that IPOPT did not solve: one line naming its status, exit code 1."""

    exit_code = 1


def check_tracking_options(args) -> bool:
    """``--controller traj+lqr``: no gain flag, ``--margin`` in (0, 1]; ``--margin`` without it
    is refused.  True for it."""
    margin = getattr(args, "margin", None)
    if args.controller != TRAJ_LQR:
        if margin is not None:
            raise CLIError(f"--margin is an option of --controller {TRAJ_LQR}: give that "
                           "controller, or leave it out")
        return False
    for key, (_, info) in GAINS.items():
        if info.cli and getattr(args, key, None) is not None:
            raise no_effect(info.flag, TRAJ_LQR)
    for dest, flag in _NOT_TRACKING:
        if given(args, dest):
            raise no_effect(flag, TRAJ_LQR)
    if margin is not None and not 0.0 < margin <= 1.0:
        raise CLIError(f"--margin must be in (0, 1] (a share of the voltage limit), got "
                       f"{margin:g}")
    return True


def plan_tracking(args, model_params, rate: float, sensors):
    """The ``traj+lqr`` controller planned on ``model_params`` at ``rate`` for the sensor chain
    ``sensors`` the controller sees; a plan that IPOPT cannot solve is one line, exit 1."""
    from furuta.studies.optimal.tracking import traj_lqr_controller  # lazy: CasADi
    from furuta.studies.optimal.tracking.design import OptimalError, PlanError  # lazy: same

    if not getattr(args, "json", False):
        print(f"{TRAJ_LQR}: planning the swing-up on this model (a plan solve of a few seconds "
              "the first time, then cached)", file=sys.stderr, flush=True)
    margin = getattr(args, "margin", None)
    try:
        return traj_lqr_controller(model_params, rate=rate, sensors=sensors,
                                   margin=TRACKING_MARGIN if margin is None else margin)
    except PlanError as exc:
        raise PlanFailed(f"{TRAJ_LQR}: {exc}") from None
    except (OptimalError, ValueError) as exc:
        raise CLIError(f"{TRAJ_LQR}: {exc}") from None
