"""The plant: parameters and presets, equations of motion, energies, linearization.

The lowest layer: it imports nothing else from the package (but :mod:`furuta.layout` and
:mod:`furuta._jit`).
"""

from furuta import _configure_cache

_configure_cache()  # numba's cache folder, before any compiled function is defined

from furuta.plant.dynamics import (  # noqa: E402
    KM,
    N_PLANT,
    PIO2_1,
    PIO2_2,
    PIO2_3,
    PLANT,
    PLANTS,
    TAU_CP,
    TAU_CR,
    TWO_OVER_PI,
    accelerations,
    amplifier,
    bias_forces,
    check_plant,
    mass_matrix,
    motor_torque,
    plant_array,
    potential_forces,
    rk4_step,
    sincos,
    wrap,
)
from furuta.plant.energy import kinetic_energy, pendulum_energy, potential_energy, total_energy  # noqa: E402
from furuta.plant.linearize import derivative, linearize  # noqa: E402
from furuta.plant.params import FIELDS, PRESETS, ParameterError, Params, get_preset  # noqa: E402

__all__ = [
    "KM", "PIO2_1", "PIO2_2", "PIO2_3", "TAU_CP", "TAU_CR", "TWO_OVER_PI", "amplifier",
    "bias_forces", "mass_matrix", "motor_torque", "potential_forces", "sincos", "PLANT", "N_PLANT",
    "PLANTS", "accelerations", "check_plant", "plant_array", "rk4_step", "wrap", "kinetic_energy",
    "pendulum_energy", "potential_energy", "total_energy", "derivative", "linearize", "FIELDS",
    "PRESETS", "ParameterError", "Params", "get_preset",
]
