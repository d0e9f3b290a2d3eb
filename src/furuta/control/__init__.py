"""Control: the feedback linearization (2), the TECS law (25) and the energies it is built on,
the energy-targeted TECS, the Åström-Furuta and Quanser energy laws, the balance LQR, the
supervisor, the registry of named controllers, and the general TECS controller of Sec. 3.

Depends on :mod:`furuta.plant` only.
"""

from furuta import _configure_cache

_configure_cache()  # numba's cache folder, before any compiled function is defined

from furuta.control.astrom import AstromFuruta  # noqa: E402
from furuta.control.constant import Constant  # noqa: E402
from furuta.control.feedback_linearization import (  # noqa: E402
    controller_model,
    fl_dp_params,
    fl_voltage,
    fl_voltage_for_accel,
)
from furuta.control.gains import ControllerError, GainInfo, gain, gains_of  # noqa: E402
from furuta.control.law import SwingLaw  # noqa: E402
from furuta.control.laws import SWING_LAWS  # noqa: E402
from furuta.control.lqr import DEFAULT_Q, DEFAULT_R, LQR  # noqa: E402
from furuta.control.quanser import QuanserEnergy  # noqa: E402
from furuta.control.registry import CONTROLLERS, DEFAULT_GAINS, GAINS, build_controller  # noqa: E402
from furuta.control.supervisor import (  # noqa: E402
    CTRL,
    MODE_BALANCE,
    MODE_KICK,
    MODE_NAMES,
    MODE_STOPPED,
    MODE_SWING,
    N_CTRL,
    Supervisor,
    control_step,
    supervise,
)
from furuta.control.tecs import TECS  # noqa: E402
from furuta.control.tecs_energy import TECSEnergy  # noqa: E402

__all__ = [
    "AstromFuruta", "Constant", "QuanserEnergy", "TECS", "TECSEnergy", "LQR", "Supervisor",
    "SwingLaw",
    "SWING_LAWS", "CONTROLLERS", "DEFAULT_GAINS", "GAINS", "build_controller",
    "ControllerError", "GainInfo", "gain", "gains_of", "controller_model", "fl_dp_params",
    "fl_voltage", "fl_voltage_for_accel", "DEFAULT_Q", "DEFAULT_R", "CTRL", "N_CTRL",
    "MODE_SWING", "MODE_BALANCE", "MODE_KICK", "MODE_STOPPED", "MODE_NAMES", "control_step",
    "supervise",
]
