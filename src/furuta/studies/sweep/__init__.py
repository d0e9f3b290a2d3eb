r"""Gain, initial-condition and robustness studies over many closed-loop runs (``furuta sweep``).

A *sweep* is a grid (``--param NAME=START:STOP:N``, repeatable: the Cartesian product, the
last option varying fastest) and/or ``--samples N`` random replicates per grid point
(``--sample NAME=LOW:HIGH``, uniform; ``--mc PCT`` perturbs the main plant parameters by up to
``PCT`` percent) on top of base settings given exactly as for ``furuta simulate``.

Every run is a deterministic function of the sweep definition and of its run index ``i``:

* grid point ``g = i // N`` and replicate ``r = i % N`` (``N = --samples``, 1 without samples);
* the sampled values depend on ``(seed, r, dimension)`` only, so every grid point sees the same
  set of perturbed plants (common random numbers: differences between gains are not noise
  from different draws);
* the sensor-noise seed depends on ``(seed, i)``.

Runs are grouped in chunks of consecutive indices; a chunk is computed by
:func:`~furuta.studies.sweep.prepare.compute_chunk` (the same function on this machine or on a
Dask worker) with the batch kernel :func:`furuta.sim.batch.run_batch`, so the table never
depends on the backend, the number of workers or the chunk size.  Each finished chunk is
written at once, atomically, to ``DIR/chunks/``; a killed sweep restarted with ``--resume``
computes only the missing chunks.

Plant parameters that are swept change the *plant* only: the controller keeps its nominal model
(preset, ``--set``; or ``--controller-preset``), so a sweep over ``Mp`` measures robustness to
model mismatch.

The modules, in the order of their dependencies:

* :mod:`~furuta.studies.sweep.definition`: the sweepable names, :class:`GridDim`,
  :class:`SampleDim`, the frozen :class:`SweepDefinition` (JSON, hash);
* :mod:`~furuta.studies.sweep.inputs`: the inputs of each run, the controllers (from the
  registry);
* :mod:`~furuta.studies.sweep.planned`: the plans of ``traj+lqr``, one per distinct rate,
  margin and sensor chain of the runs;
* :mod:`~furuta.studies.sweep.prepare`: the controller designed on ``--controller-preset``,
  :func:`compute_chunk`;
* :mod:`~furuta.studies.sweep.validate`: :func:`make_definition`, the checks of every value;
* :mod:`~furuta.studies.sweep.store`: the output folder, the chunk files, resuming;
* :mod:`~furuta.studies.sweep.summary`, :mod:`~furuta.studies.sweep.plots`,
  :mod:`~furuta.studies.sweep.table`: ``summary.json``, the figures, ``runs.parquet`` and
  :class:`SweepResult`;
* :mod:`~furuta.studies.sweep.run`: the time estimate, the progress line, :func:`run_sweep`;
* :mod:`~furuta.studies.sweep.backends`: this process or a Dask cluster.

The command line is :mod:`furuta.cli.sweep`.
"""

from furuta._lazy import lazy_exports

#: the package's names, loaded on first use: module -> names
__getattr__, __dir__ = lazy_exports(__name__, {
    "backends": ("BackendError", "DaskBackend", "LocalBackend"),
    "definition": ("GridDim", "SampleDim", "SweepDefinition", "SweepError", "kind_of",
                   "parse_grid", "parse_sample"),
    "prepare": ("compute_chunk", "prepared"),
    "run": ("run_sweep",),
    "table": ("SweepResult", "assemble"),
    "validate": ("make_definition",),
})

__all__ = [
    "BackendError", "DaskBackend", "GridDim", "LocalBackend", "SampleDim", "SweepDefinition",
    "SweepError", "SweepResult", "assemble", "compute_chunk", "kind_of", "make_definition",
    "parse_grid", "parse_sample", "prepared", "run_sweep",
]
