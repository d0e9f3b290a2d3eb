r"""The one compiled function of the identification: open-loop predictions of many windows.

A window starts from an estimated state and is integrated sample by sample with the recorded
voltages, by the model's own RK4 step (:func:`furuta.plant.dynamics.rk4_step`, the function
every simulator of the package calls), for several parameter sets at once: the current estimate
and its finite-difference perturbations, so that one call gives a whole Jacobian.  The windows
and the parameter sets are independent, so they are spread over the cores: :func:`predict_windows`
runs the jobs of one slice and releases the GIL, and :func:`predict_all` gives each thread a slice
(:mod:`furuta.sim.threads`).

Why a kernel of its own: :func:`furuta.simulate` and :func:`furuta.sim.batch.run_batch` run a
closed loop (sensors, supervisor, controller) and ``run_batch`` keeps only the metrics, while a
prediction-error fit needs the open-loop trajectory under a *given* voltage sequence, tens of
thousands of short windows per evaluation.  Driving ``simulate`` with a Python callable costs
about 10 us per sample, some 3 s per evaluation of a 10-minute record; this loop costs about as
much per evaluation as one RK4 step per sample and parameter set.

Input delay
-----------
The voltage logged at sample ``k`` reaches the motor ``d`` seconds later.  With ``d = m h + f``
(``h`` the hold length, ``0 <= f < h``) the hold interval ``[t_k, t_k + h)`` sees the voltage of
sample ``k - m - 1`` for its first ``f`` seconds and that of sample ``k - m`` after, so it is
integrated in two pieces, each with its share of the RK4 steps (at least one).  Before the
first sample of a record the motor is taken to be at 0 V.  The prediction is continuous in
``d``, which lets the fit estimate it like any parameter.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.np.unsafe.ndarray import to_fixed_tuple

from furuta._compiling import first_call
from furuta._jit import JIT
from furuta.plant.dynamics import N_PLANT, amplifier, rk4_step
from furuta.sim.threads import num_threads, run_parts


@njit(**JIT, nogil=True)
def predict_windows(first, last, plants, delays, substeps, kind, x0, start, length, lo, offset,
                    volts, hold, out):
    """Predicted ``(theta, alpha)`` of jobs ``first .. last - 1``, job ``s * W + w`` being
    window ``w`` of ``W`` for parameter set ``s`` (:func:`predict_all` runs every job).

    ``plants`` is ``(S, K, N_PLANT)``: set ``s`` in its variant ``kind[w]`` for window ``w``
    (e.g. the arm held fixed); ``delays`` ``(S,)`` input delays [s]; ``substeps`` ``(S,)`` RK4
    steps per hold interval.  Window ``w`` starts at sample ``start[w]`` of the
    concatenated records from the state ``x0[w]`` and lasts ``length[w]`` samples; ``lo[w]`` is
    the first sample of its record.  ``volts`` and ``hold`` are the logged voltage of each
    sample and the time to the next one.  ``out[s, offset[w] + j]`` receives the angles ``j``
    samples after the start (``j = 0`` is the initial state).
    """
    n_sets = plants.shape[0]
    n_win = x0.shape[0]
    for job in range(first, min(last, n_sets * n_win)):
        s = job // n_win
        w = job - s * n_win
        p = to_fixed_tuple(plants[s, kind[w]], N_PLANT)
        d = delays[s]
        sub = substeps[s]
        th, al, thd, ald = x0[w, 0], x0[w, 1], x0[w, 2], x0[w, 3]
        o = offset[w]
        out[s, o, 0] = th
        out[s, o, 1] = al
        first = lo[w]
        for j in range(length[w] - 1):
            k = start[w] + j
            h = hold[k]
            m = int(np.floor(d / h))
            f = d - m * h
            ka = k - m - 1
            kb = k - m
            va = amplifier(volts[ka], p) if ka >= first else 0.0
            vb = amplifier(volts[kb], p) if kb >= first else 0.0
            if f > 1e-12 * h:  # the pieces get RK4 steps in proportion to their lengths
                na = max(1, int(np.ceil(sub * f / h - 1e-9)))
                nb = max(1, int(np.ceil(sub * (h - f) / h - 1e-9)))
            else:
                na = 0
                nb = sub
            # one loop over both pieces: a single inlined copy of the RK4 step (compile time)
            for i in range(na + nb):
                if i < na:
                    v, hs = va, f / na
                else:
                    v, hs = vb, (h - f) / nb
                th, al, thd, ald = rk4_step(th, al, thd, ald, v, hs, p)
            out[s, o + j + 1, 0] = th
            out[s, o + j + 1, 1] = al


def predict_all(plants, delays, substeps, kind, x0, start, length, lo, offset, volts, hold,
                out) -> None:
    """Every job of :func:`predict_windows`, in one contiguous slice of jobs per thread."""
    jobs = plants.shape[0] * x0.shape[0]
    n = max(1, min(num_threads(), jobs))
    cuts = np.linspace(0, jobs, n + 1).round().astype(np.int64)
    if not predict_windows.signatures:  # compile (or load) on this thread, then spread the work
        with first_call("the identification kernel"):
            predict_windows(0, 0, plants, delays, substeps, kind, x0, start, length, lo, offset,
                            volts, hold, out)
    run_parts(predict_windows, [(int(a), int(b), plants, delays, substeps, kind, x0, start,
                                 length, lo, offset, volts, hold, out)
                                for a, b in zip(cuts[:-1], cuts[1:], strict=True)])
