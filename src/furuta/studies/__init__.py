"""Studies built on the simulator: parameter sweeps, the robustness study, the reproduction of
the paper and the speed benchmarks.  Depends on :mod:`furuta.sim` and below."""

