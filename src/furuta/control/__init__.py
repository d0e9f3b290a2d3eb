"""Control: the feedback linearization (2), the TECS law (25) and the energies it is built on,
the energy-targeted TECS, the Åström-Furuta and Quanser energy laws, the balance LQR, the
supervisor, the registry of named controllers, and the general TECS controller of Sec. 3.

Depends on :mod:`furuta.plant` only.
"""

from furuta._lazy import lazy_exports

#: the package's names, loaded on first use: module -> names.  Lazy also so that a plugin law's
#: module can import ``furuta.control.gains`` and ``furuta.control.law`` before the registry
#: (``furuta.control.laws``) exists: the registry imports the plugins when it is built.
__getattr__, __dir__ = lazy_exports(__name__, {
    "astrom": ("AstromFuruta",),
    "constant": ("Constant",),
    "external": ("PythonLaw",),
    "feedback_linearization": ("controller_model", "fl_dp_params", "fl_voltage",
                               "fl_voltage_for_accel"),
    "gains": ("ControllerError", "GainInfo", "gain", "gains_of"),
    "law": ("SwingLaw",),
    "laws": ("SWING_LAWS",),
    "lqr": ("DEFAULT_Q", "DEFAULT_R", "LQR"),
    "quanser": ("QuanserEnergy",),
    "simurlacra": ("SimuRLacraEnergy",),
    "registry": ("CONTROLLERS", "DEFAULT_GAINS", "GAINS", "build_controller"),
    "supervisor": ("CTRL", "MODE_BALANCE", "MODE_KICK", "MODE_NAMES", "MODE_STOPPED",
                   "MODE_SWING", "N_CTRL", "Supervisor", "control_step", "supervise"),
    "tecs": ("TECS",),
    "tecs_energy": ("TECSEnergy",),
})

__all__ = [
    "AstromFuruta", "Constant", "QuanserEnergy", "TECS", "TECSEnergy", "SimuRLacraEnergy", "LQR",
    "Supervisor", "SwingLaw", "PythonLaw",
    "SWING_LAWS", "CONTROLLERS", "DEFAULT_GAINS", "GAINS", "build_controller",
    "ControllerError", "GainInfo", "gain", "gains_of", "controller_model", "fl_dp_params",
    "fl_voltage", "fl_voltage_for_accel", "DEFAULT_Q", "DEFAULT_R", "CTRL", "N_CTRL",
    "MODE_SWING", "MODE_BALANCE", "MODE_KICK", "MODE_STOPPED", "MODE_NAMES", "control_step",
    "supervise",
]
