"""Batch simulation: many closed-loop runs in one compiled kernel, on every core.

Runs are advanced :data:`LANES` at a time by one thread (:func:`run_lanes`), in lockstep: at
each sample every lane does the discrete part of the loop with the same function as a single
``simulate`` call (:func:`furuta.sim.loop.sample_control`: sensors, supervisor, controller,
delay, amplifier, metrics), then one loop over the lanes integrates the hold interval with
:func:`furuta.plant.dynamics.rk4_step`.  That loop has no branches and no library calls (the model's
sine and cosine are :func:`furuta.plant.dynamics.sincos`), so the compiler turns it into SIMD
instructions that integrate 4 or 8 runs per instruction.  Each lane performs exactly the
floating-point operations of the run alone, so run ``i`` of a batch is bit-for-bit the run
``simulate`` would produce (``tests/test_batch.py``), whatever the batch, its order or its
grouping.  Only the metrics are kept (``N_MET`` floats = 160 bytes per run), so memory is
bounded for millions of runs.

Inputs may be shared (1-D) or per run (2-D, one row per run); shared inputs are broadcast
without copying.
"""

from __future__ import annotations

import time

import numba
import numpy as np
from numba import njit

from furuta._compiling import first_call
from furuta._inputs import (
    LIBRARY_LIFT,
    MAX_RUN_SAMPLES,
    MAX_SUBSTEPS,
    SEED_MAX,
    WorkError,
    check_run_work,
    check_whole,
)
from furuta._jit import JIT, JIT_INLINE_NORC, JIT_NORC, prefer_wide_vectors
from furuta.constants import DEFAULT_RATE
from furuta.control.laws import PYTHON_CODE, STEP_CODES, SWING_LAWS, TABLE_CODES
from furuta.control.supervisor import (
    C_CATCH,
    C_MODEL,
    CTRL,
    N_CSTATE,
    N_CTRL,
    NO_TABLE,
    initial_cstate,
)
from furuta.plant.dynamics import N_PLANT, TAU_CP, TAU_CR, rk4_step
from furuta.sim._tuples import column_tuple_with, row_tuple
from furuta.sim.loop import sample_control
from furuta.sim.metrics import N_MET, check_divergence, metrics_dict, metrics_init
from furuta.sim.sensors import FILTER0, N_SENS, N_SSTATE, seed_rng
from furuta.sim.threads import num_threads, run_parts

C_SWING = CTRL.at.swing

#: runs advanced together by one thread; their integration is one SIMD loop over the lanes
LANES = 16


@njit(**JIT_INLINE_NORC)
def lane_plant(P, j, tau_cr, tau_cp):
    """Plant of lane ``j`` as a tuple, from the lane-major ``(N_PLANT, LANES)`` array ``P``,
    with the Coulomb levels ``tau_cr``, ``tau_cp`` given apart: a group without Coulomb
    friction passes the constants 0.0, so the model's friction branch is removed at compile
    time and the lane loop vectorizes (same values: the branch is not taken either way)."""
    return column_tuple_with(P, j, N_PLANT, TAU_CR, tau_cr, TAU_CP, tau_cp)


#: the per-lane scratch rows of :func:`run_lanes`: the state, voltage, hold step and time
_SCRATCH = 7


@njit(**JIT_NORC)
def run_lanes(runs, x0, plants, ctrls, tabs, tab_at, sens, seeds, periods, counts, substeps,
              out, Z, FILT, CST, STATE, RING, MET, P, active, rng):
    """Runs ``runs`` (at most :data:`LANES`, all with the same ``substeps``) in lockstep.

    Sample by sample, each lane does its discrete part (:func:`~furuta.sim.loop.sample_control`,
    branchy, one lane after the other), then all lanes integrate the hold interval together:
    the loop over lanes around :func:`~furuta.plant.dynamics.rk4_step` has no branches and no
    calls, so it compiles to SIMD instructions.  Lane ``j`` performs exactly the operations of
    :func:`~furuta.sim.loop.run_kernel` on run ``runs[j]``, so its metrics (``out`` rows) are
    bit-for-bit those of the run alone; finished lanes integrate a zero-length step until the
    slowest lane is done.

    Run ``i``'s controller reads the table ``tabs[tab_at[2 i]:tab_at[2 i + 1]]`` (read-only).
    ``Z`` to ``rng`` are the scratch arrays of :func:`run_groups` (at least :data:`LANES`
    lanes each), so this function allocates nothing and is compiled without reference
    counting (``JIT_NORC``): the row views it hands to the sensors and metrics cost nothing.
    The SIMD loop uses the CPU's widest vectors (:func:`furuta._jit.prefer_wide_vectors`).
    """
    prefer_wide_vectors()
    w = runs.shape[0]
    sub = substeps[runs[0]]
    TH, AL, TD, AD, V, HS, TT = Z[0], Z[1], Z[2], Z[3], Z[4], Z[5], Z[6]
    coulomb = False
    n_max = 0
    for j in range(w):
        i = runs[j]
        TT[j] = 0.0
        active[j] = True
        for r in range(N_SSTATE):
            RING[j, r] = 0.0
        TH[j], AL[j], TD[j], AD[j] = x0[i, 0], x0[i, 1], x0[i, 2], x0[i, 3]
        FILT[j, 0], FILT[j, 1], FILT[j, 2], FILT[j, 3], FILT[j, 4] = FILTER0
        cs0 = initial_cstate(ctrls[i])
        for r in range(N_CSTATE):
            CST[j, r] = cs0[r]
        seed_rng(seeds[i], rng)
        STATE[j] = rng[0]
        for r in range(N_PLANT):  # element by element: no shape check to compile
            P[r, j] = plants[i, r]
        coulomb = coulomb or plants[i, TAU_CR] != 0.0 or plants[i, TAU_CP] != 0.0
        metrics_init(MET[j], ctrls[i, C_CATCH])
        n_max = max(n_max, counts[i])
    for k in range(n_max + 1):
        going = False
        for j in range(w):
            V[j] = 0.0
            HS[j] = 0.0
            if not active[j]:
                continue
            i = runs[j]
            plant = row_tuple(plants, i, N_PLANT)
            c = row_tuple(ctrls, i, N_CTRL)
            s = row_tuple(sens, i, N_SENS)
            n = counts[i]
            if tabs is None:  # no law with memory in the batch: compiled without them
                filt, cstate, STATE[j], v, h, _ = sample_control(
                    k, n, TT[j], (TH[j], AL[j], TD[j], AD[j]),
                    (FILT[j, 0], FILT[j, 1], FILT[j, 2], FILT[j, 3], FILT[j, 4]),
                    row_tuple(CST, j, N_CSTATE), STATE[j], plant, c, c[C_MODEL:], None, s,
                    periods[i], RING[j], MET[j])
            else:
                filt, cstate, STATE[j], v, h, _ = sample_control(
                    k, n, TT[j], (TH[j], AL[j], TD[j], AD[j]),
                    (FILT[j, 0], FILT[j, 1], FILT[j, 2], FILT[j, 3], FILT[j, 4]),
                    row_tuple(CST, j, N_CSTATE), STATE[j], plant, c, c[C_MODEL:],
                    tabs[tab_at[2 * i]:tab_at[2 * i + 1]], s, periods[i], RING[j], MET[j])
            FILT[j, 0], FILT[j, 1], FILT[j, 2], FILT[j, 3], FILT[j, 4] = filt
            for r in range(N_CSTATE):
                CST[j, r] = cstate[r]
            if k == n:
                active[j] = False
                continue
            V[j] = v
            HS[j] = h / sub
            TT[j] += h
            going = True
        if not going:
            break
        # the hold interval, as simulate.integrate does it, for all lanes at once
        for _ in range(sub):
            if coulomb:
                for j in range(w):
                    TH[j], AL[j], TD[j], AD[j] = rk4_step(
                        TH[j], AL[j], TD[j], AD[j], V[j], HS[j],
                        lane_plant(P, j, P[TAU_CR, j], P[TAU_CP, j]))
            else:
                for j in range(w):
                    TH[j], AL[j], TD[j], AD[j] = rk4_step(
                        TH[j], AL[j], TD[j], AD[j], V[j], HS[j], lane_plant(P, j, 0.0, 0.0))
        for j in range(w):
            if active[j] and not check_divergence((TH[j], AL[j], TD[j], AD[j]), TT[j],
                                                  MET[j]):
                active[j] = False
    for j in range(w):
        for r in range(N_MET):
            out[runs[j], r] = MET[j, r]


@njit(**JIT, nogil=True)
def run_groups(first, stride, order, bounds, x0, plants, ctrls, tabs, tab_at, sens, seeds,
               periods, counts, substeps, out):
    """Groups ``first, first + stride, ...`` of the batch (group ``g`` is the runs
    ``order[bounds[g]:bounds[g + 1]]``), one :func:`run_lanes` call each.  It releases the GIL:
    :func:`run_batch` gives thread ``t`` of ``stride`` the groups from ``t``, so with the groups
    longest first (:func:`lane_groups`) every thread gets a similar mix of long and short runs."""
    Z = np.zeros((_SCRATCH, LANES))
    FILT = np.zeros((LANES, len(FILTER0)))
    CST = np.zeros((LANES, N_CSTATE))
    STATE = np.zeros(LANES, dtype=np.uint64)
    RING = np.zeros((LANES, N_SSTATE))
    MET = np.zeros((LANES, N_MET))  # this thread's own rows, copied to ``out`` per group
    P = np.zeros((N_PLANT, LANES))
    active = np.ones(LANES, dtype=np.bool_)
    rng = np.zeros(1, dtype=np.uint64)
    for g in range(first, bounds.shape[0] - 1, stride):
        run_lanes(order[bounds[g]:bounds[g + 1]], x0, plants, ctrls, tabs, tab_at, sens, seeds,
                  periods, counts, substeps, out, Z, FILT, CST, STATE, RING, MET, P, active,
                  rng)


_I1, _F1 = numba.int64[::1], numba.float64[::1]
_SHARED_OR_PER_RUN = numba.types.Array(numba.float64, 2, "A", readonly=True)
_TABLES = numba.types.Array(numba.float64, 1, "C", readonly=True)
#: the one signature of the batch kernel: the plant, controller and sensor blocks are typed
#: as read-only arrays of any layout, so a block shared by every run (a zero-stride broadcast)
#: and a block with one row per run (C-contiguous) use the same machine code.  Left to itself,
#: numba compiles one kernel per combination of the two (8 of them).
_KERNEL_SIG = (numba.int64, numba.int64, _I1, _I1, numba.float64[:, ::1], _SHARED_OR_PER_RUN,
               _SHARED_OR_PER_RUN, _TABLES, _I1, _SHARED_OR_PER_RUN, numba.uint64[::1], _F1,
               _I1, _I1, numba.float64[:, ::1])
#: the same kernel for a batch without a law with memory (``tabs = None``): compiled without
#: those laws, so that the laws without memory run as fast as in a registry without them
_PLAIN_SIG = (*_KERNEL_SIG[:7], numba.types.none, *_KERNEL_SIG[8:])

#: the time the first :func:`_kernel` call of this process took
_READY_S: list[float] = []
_COMPILED: set[bool] = set()


def _kernel(plain: bool = True):
    """The batch kernel, compiled (or loaded from the cache) for :data:`_PLAIN_SIG` (``plain``)
    or :data:`_KERNEL_SIG` on first use of each; later calls convert their arguments to those
    signatures instead of compiling again."""
    if plain not in _COMPILED:
        t0 = time.perf_counter()
        with first_call("the batch kernel"):
            run_groups.disable_compile(False)
            run_groups.compile(_PLAIN_SIG if plain else _KERNEL_SIG)
            run_groups.disable_compile()
        _COMPILED.add(plain)
        if not _READY_S:
            _READY_S.append(time.perf_counter() - t0)
    return run_groups


def kernel_ready_s() -> float:
    """Seconds this process spent getting the batch kernel ready: its compilation, or its load
    from the cache (once per process; a Dask worker reports it to the sweep summary)."""
    _kernel()
    return _READY_S[0]


def lane_groups(counts: np.ndarray, substeps: np.ndarray, lanes: int = LANES
                ) -> tuple[np.ndarray, np.ndarray]:
    """Runs ordered by ``substeps`` and decreasing length and cut into groups of at most
    ``lanes`` with one ``substeps`` each: ``(order, bounds)``, group ``g`` being
    ``order[bounds[g]:bounds[g+1]]``.  Runs of similar length share a group, so few lanes idle;
    the grouping never changes a result."""
    order = np.lexsort((-counts, substeps)).astype(np.int64)
    cuts = [0]
    ss = substeps[order]
    for a in range(1, len(order) + 1):
        if a == len(order) or ss[a] != ss[cuts[-1]] or a - cuts[-1] == lanes:
            cuts.append(a)
    return order, np.asarray(cuts, dtype=np.int64)


def _rows(a, n: int, width: int, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        if a.shape[0] != width:
            raise ValueError(f"{name} must have {width} entries, got {a.shape[0]}")
        return np.broadcast_to(a, (n, width))
    if a.shape != (n, width):
        raise ValueError(f"{name} must be ({n}, {width}), got {a.shape}")
    return np.ascontiguousarray(a)


def _whole_per_run(a, n: int, name: str, lo: int, hi: int, dtype) -> np.ndarray:
    """Whole numbers in ``[lo, hi]``, a scalar or one per run, as ``dtype``; a fraction, a
    boolean or a value that is not a number is refused naming ``name``."""
    a = np.asarray(a)
    kind = a.dtype.kind
    if kind == "O":
        a = np.array([check_whole(v, name, lo, hi) for v in a.reshape(-1)],
                     dtype=dtype).reshape(a.shape)
    elif kind not in "iuf":
        raise TypeError(f"{name} must be whole numbers, got {a.dtype} values")
    elif a.size:
        if kind == "f" and not np.all(np.isfinite(a) & (a == np.floor(a))):
            bad = a.reshape(-1)[~(np.isfinite(a) & (a == np.floor(a))).reshape(-1)][0]
            raise ValueError(f"{name} must be whole numbers, got {bad}")
        if a.min() < lo or (a.max() >= float(hi) + 1 if kind == "f" else a.max() > hi):
            raise ValueError(f"{name} must be in [{lo}, {hi}]")
    return _per_run(a, n, dtype, name)


def _per_run(a, n: int, dtype, name: str) -> np.ndarray:
    a = np.asarray(a, dtype=dtype)
    if a.ndim == 0:
        return np.full(n, a, dtype=dtype)
    if a.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have {n} entries")
    return np.ascontiguousarray(a)


def _read_only(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.flags.writeable:
        a = a.copy()
        a.setflags(write=False)
    return a


def _tables(tables, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The controllers' tables as one read-only array and where run ``i``'s table is in it,
    ``tab_at[2 i]:tab_at[2 i + 1]``.  ``tables`` is None (no law reads one), one array (shared
    by every run) or a sequence of ``n`` arrays (each run's ``Supervisor.table()``)."""
    if tables is None:
        return NO_TABLE, np.zeros(2 * n, dtype=np.int64)
    if isinstance(tables, np.ndarray) and tables.ndim <= 1:
        at = np.zeros(2 * n, dtype=np.int64)
        at[1::2] = tables.size
        return _read_only(tables.ravel()), at
    tables = list(tables)
    if len(tables) != n:
        raise ValueError(f"tables must be one array or {n} arrays, got {len(tables)}")
    # the same array object given for several runs is stored once (a sweep or a study hands
    # the one table of a controller to each of its runs)
    where: dict[int, tuple[int, int]] = {}
    parts: list[np.ndarray] = []
    at = np.empty(2 * n, dtype=np.int64)
    end = 0
    for i, tab in enumerate(tables):
        span = where.get(id(tab))
        if span is None:
            row = np.asarray(tab, dtype=np.float64).ravel()
            parts.append(row)
            span = where[id(tab)] = (end, end + row.shape[0])
            end += row.shape[0]
        at[2 * i], at[2 * i + 1] = span
    return _read_only(np.concatenate(parts) if parts else np.zeros(0)), at


def run_batch(x0, plants, ctrls, sens, *, seeds=0, rate=DEFAULT_RATE, t_final=10.0, substeps=1,
              tables=None, allow_long: bool = False) -> np.ndarray:
    """Metrics of ``len(x0)`` runs as an ``(N, N_MET)`` array (see :func:`metrics_table`).

    ``plants``, ``ctrls`` and ``sens`` are packed arrays (``plant_array``,
    ``Supervisor.pack``, ``Sensors.pack``), shared (1-D) or one row per run; ``seeds``, ``rate``,
    ``t_final`` and ``substeps`` are scalars or one value per run; ``tables`` the controllers'
    tables (``Supervisor.table``) of a law that reads one: one array shared by every run, or one
    per run.
    The work bound of every
    command applies (:func:`furuta._inputs.check_run_work`): a run of more than
    :data:`~furuta._inputs.SINGLE_RUN_LIMIT` RK4 steps, or more than
    :data:`~furuta._inputs.BATCH_LIMIT` in all, is refused unless ``allow_long=True``.
    """
    x0 = np.asarray(x0, dtype=np.float64)
    if x0.ndim == 1 and x0.shape[0] == 4:
        x0 = x0[None]
    if x0.ndim != 2 or x0.shape[1] != 4:
        raise ValueError(f"x0 must be (N, 4) (or 4 numbers for one run), got shape {x0.shape}")
    x0 = np.ascontiguousarray(x0)
    n = x0.shape[0]
    rate = _per_run(rate, n, np.float64, "rate")
    t_final = _per_run(t_final, n, np.float64, "t_final")
    if not (np.all(np.isfinite(rate)) and np.all(np.isfinite(t_final))):
        raise ValueError("rate and t_final must be finite")
    if np.any(rate <= 0) or np.any(t_final <= 0):
        raise ValueError("rate and t_final must be > 0")
    substeps = _whole_per_run(substeps, n, "substeps", 1, MAX_SUBSTEPS, np.int64)
    seeds = _whole_per_run(seeds, n, "seeds", 0, SEED_MAX, np.uint64)
    samples = np.rint(t_final * rate)
    if n and not np.all(samples <= MAX_RUN_SAMPLES):
        raise ValueError("a run of more than 2**53 samples (t_final x rate): the kernel's "
                         "sample times and counts stay exact only up to that")
    counts = samples.astype(np.int64)
    if n:
        steps = samples * substeps  # float64: the bound, not the kernel, reads them
        worst = int(np.argmax(steps))
        try:
            check_run_work(n, int(counts[worst]) * int(substeps[worst]), allow_long,
                           lift=LIBRARY_LIFT, total=int(steps.sum()))
        except WorkError as exc:
            raise ValueError(str(exc)) from None
    out = np.empty((n, N_MET))
    if n == 0:
        return out
    order, bounds = lane_groups(counts, substeps)
    stride = max(1, min(num_threads(), len(bounds) - 1))
    if PYTHON_CODE in set(np.unique(np.asarray(ctrls)[..., C_SWING]).tolist()):
        raise ValueError("a Python controller cannot run in the compiled batch engine: run it "
                         "with furuta.simulate(engine='python') or furuta.ClosedLoop")
    if tables is None and TABLE_CODES:
        codes = set(np.unique(np.asarray(ctrls)[..., C_SWING]).tolist())
        if codes & TABLE_CODES:
            law = SWING_LAWS[int(min(codes & TABLE_CODES))]
            raise ValueError(f"the {law.title or law.name} law reads a table: give run_batch "
                             "its tables (Supervisor.table())")
    tabs, tab_at = _tables(tables, n)
    if tables is None and not (set(np.unique(np.asarray(ctrls)[..., C_SWING]).tolist())
                               & STEP_CODES):
        tabs = None  # no law with memory: the kernel compiled without them
    args = (order, bounds, x0, _rows(plants, n, N_PLANT, "plants"),
            _rows(ctrls, n, N_CTRL, "ctrls"), tabs, tab_at, _rows(sens, n, N_SENS, "sens"),
            seeds, 1.0 / rate, counts, substeps, out)
    run_parts(_kernel(tabs is None), [(t, stride) + args for t in range(stride)])
    return out


def metrics_table(met: np.ndarray) -> list[dict]:
    """The rows of :func:`run_batch` as metric dictionaries (as ``Result.metrics``)."""
    return [metrics_dict(row) for row in met]
