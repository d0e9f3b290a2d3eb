"""furuta: Furuta pendulum (Quanser QUBE-Servo) models, the TECS swing-up of
Rodríguez-Cortés (Kybernetika 2018), energy-based baselines, LQR balance and fast simulation.

State convention everywhere: ``x = [theta, alpha, theta_dot, alpha_dot]`` with ``alpha = 0``
hanging down and ``alpha = +-pi`` upright, signs as in eq. (1) of the paper.

The layers, from the bottom (``docs/architecture.md``): :mod:`furuta.plant` (parameters,
equations of motion), :mod:`furuta.control` (the laws, the supervisor, the registry),
:mod:`furuta.sim` (sensors, the per-sample loop, single runs, batches, the stepper),
:mod:`furuta.studies` (sweeps, robustness, the paper's reproduction, benchmarks),
:mod:`furuta.viz` (plots, animations) and :mod:`furuta.cli`.

The names below are loaded on first use (PEP 562): ``import furuta`` alone imports neither
numpy nor numba, so that ``furuta --version`` and ``furuta --help`` answer at once.
"""

from __future__ import annotations

import importlib

from furuta._version import __version__

#: the public API: name -> the module that defines it
_EXPORTS = {
    **dict.fromkeys(("CONTROLLERS", "LQR", "TECS", "AstromFuruta", "Constant", "ControllerError",
                     "QuanserEnergy", "TECSEnergy", "SimuRLacraEnergy", "Supervisor", "SwingLaw",
                     "PythonLaw", "build_controller", "controller_model"), "furuta.control"),
    **dict.fromkeys(("PRESETS", "ParameterError", "Params", "get_preset", "linearize",
                     "plant_array", "wrap"), "furuta.plant"),
    **dict.fromkeys(("IDEAL", "QUBE", "ClosedLoop", "Result", "Sensors", "SimulationError",
                     "simulate"), "furuta.sim"),
}

__all__ = [
    "Params", "PRESETS", "get_preset", "ParameterError", "plant_array", "linearize", "wrap",
    "TECS", "AstromFuruta", "QuanserEnergy", "TECSEnergy", "SimuRLacraEnergy", "Constant", "LQR",
    "Supervisor", "SwingLaw", "PythonLaw",
    "ControllerError", "CONTROLLERS", "build_controller", "controller_model", "Sensors",
    "IDEAL", "QUBE", "simulate", "ClosedLoop", "Result", "SimulationError", "__version__",
]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
    else:
        raise AttributeError(f"module 'furuta' has no attribute {name!r}")
    globals()[name] = value  # once loaded, an ordinary attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
