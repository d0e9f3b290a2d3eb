"""Studies built on the simulator: parameter sweeps, the robustness study, the reproduction of
the paper and the speed benchmarks.  Depends on :mod:`furuta.sim` and below."""

from furuta import _configure_cache

_configure_cache()  # numba's cache folder, before any compiled function is defined

