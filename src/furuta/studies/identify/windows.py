r"""Windows of the records, and the model's predictions of them.

Each record's usable stretches (:func:`furuta.studies.identify.data.usable_mask`) are cut into
*blocks* of ``max(horizon, EVAL_HORIZON)`` seconds.  Every ``holdout_every``-th block is held
out of the fit; the rest are cut into *fit windows* of ``horizon`` seconds.  In held-out blocks,
and in every block of a record given for validation only, an *evaluation window* of
:data:`EVAL_HORIZON` seconds starts every :data:`EVAL_STRIDE` seconds (they overlap: every
prediction point is used, which narrows the spread of the measured error); on them the prediction
error at 40, 100 and 200 ms is measured.  An evaluation window begins ``past`` (default
:data:`PAST`) seconds earlier: from that past alone the model being evaluated estimates its state
(as a controller's observer would), then predicts.

A window is predicted from its estimated start state with the recorded voltages
(:func:`furuta.studies.identify.kernel.predict_all`).  A record whose pendulum angle was not
logged has a single window from its first sample, with the pendulum taken to hang at rest there
(its state cannot be estimated later on).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from furuta.plant.dynamics import JR, LR, MP, PLANT, TAU_CP, TAU_CR, VCOUL, VMAX, plant_array
from furuta.plant.params import FIELDS, Params
from furuta.studies.identify.data import (
    STATE_HALF_WIDTH,
    Record,
    local_state,
    segments,
    usable_mask,
)
from furuta.studies.identify.kernel import predict_all

#: length [s] of the evaluation windows: the longest lead time reported
EVAL_HORIZON = 0.2
#: the past [s] from which an evaluation window's state is estimated, with the model evaluated
PAST = 0.1
#: evaluation windows of a held-out block start this often [s] (one of the lead times)
EVAL_STRIDE = 0.04
#: lead times [s] of the reported prediction errors
LEADS = (0.04, 0.1, 0.2)
#: arm inertia [kg m^2] that stands for an arm held fixed (1e7 times the QUBE's)
HELD_INERTIA = 1e3
#: a record without the pendulum angle is one window of at most this long [s]
SINGLE_MAX = 3.0
#: a fit window shorter than this fraction of the horizon is dropped
MIN_FRACTION = 0.5
#: largest product of an RK4 step and the smooth Coulomb law's slope over the joint's inertia
#: (RK4 is stable to 2.78 on the real axis; the `realistic` fidelity runs a 500 Hz QUBE at 2.1)
STIFF_STEP = 2.5
#: the extra, non-``Params`` quantities a fit can estimate: the input delay [s], a constant
#: offset of the pendulum encoder's zero [rad] and the arm's total viscous damping
#: ``B_arm = Dr + kt km / Rm`` [N m s/rad] (what angle data see of ``Dr`` and ``km``)
EXTRA = ("delay", "alpha_offset", "B_arm")


@dataclass
class Windows:
    """Windows over the concatenated records (sample indices into :class:`Data`)."""

    start: np.ndarray
    length: np.ndarray
    lo: np.ndarray
    kind: np.ndarray  # 0: free arm, 1: arm held
    record: np.ndarray
    x0: np.ndarray  # (W, 4) estimated start states
    past: np.ndarray = None  # evaluation windows: samples of past data before the prediction
    offset: np.ndarray = None  # first row of each window in the prediction array
    total: int = 0

    def __post_init__(self) -> None:
        if self.past is None:
            self.past = np.zeros(len(self.start), dtype=np.int64)
        self.offset = np.concatenate([[0], np.cumsum(self.length)[:-1]]).astype(np.int64) \
            if len(self.length) else np.zeros(0, dtype=np.int64)
        self.total = int(self.length.sum())

    def __len__(self) -> int:
        return len(self.start)

    def rows(self, w: int) -> slice:
        return slice(int(self.offset[w]), int(self.offset[w] + self.length[w]))

    def subset(self, idx) -> Windows:
        return Windows(self.start[idx], self.length[idx], self.lo[idx], self.kind[idx],
                       self.record[idx], self.x0[idx], self.past[idx])


@dataclass
class Data:
    """The records laid end to end (the kernel's ``volts`` and ``hold``) and their angles."""

    records: list[Record]
    first: np.ndarray  # first global sample of each record
    t: np.ndarray
    volts: np.ndarray
    hold: np.ndarray
    angles: np.ndarray  # (n, 2) measured theta, alpha; nan where not measured

    @classmethod
    def of(cls, records: list[Record]) -> Data:
        first = np.concatenate([[0], np.cumsum([r.samples for r in records])[:-1]])
        ang = []
        for r in records:
            th = r.theta if r.has_theta else np.full(r.samples, math.nan)
            al = r.alpha if r.has_alpha else np.full(r.samples, math.nan)
            ang.append(np.column_stack([th, al]))
        return cls(records, first.astype(np.int64), np.concatenate([r.t for r in records]),
                   np.concatenate([r.voltage for r in records]).astype(float),
                   np.concatenate([r.hold for r in records]), np.concatenate(ang))


def _start_state(rec: Record, k: int, a: int, b: int) -> tuple[float, float, float, float]:
    """Start state at sample ``k`` from the samples of ``[a, b)`` near it."""
    th, thd = (local_state(rec.t, rec.theta, k, a, b, STATE_HALF_WIDTH) if rec.has_theta
               else (0.0, 0.0))
    al, ald = (local_state(rec.t, rec.alpha, k, a, b, STATE_HALF_WIDTH) if rec.has_alpha
               else (0.0, 0.0))
    return th, al, thd, ald


def _cut(t: np.ndarray, a: int, b: int, span: float) -> list[tuple[int, int]]:
    """``[a, b)`` cut into consecutive pieces ``[i, j]`` (``j`` inclusive) of ``span`` seconds."""
    out = []
    i = a
    while i < b - 1:
        j = min(b - 1, int(np.searchsorted(t, t[i] + span - 1e-9)))
        out.append((i, j))
        i = j
    return out


def _eval_starts(t: np.ndarray, a: int, b: int, stride: float) -> list[tuple[int, int]]:
    """Evaluation windows ``[i, j]`` of :data:`EVAL_HORIZON` seconds inside ``[a, b]``, one
    starting every ``stride`` seconds."""
    out = []
    t0, i = t[a], a - 1
    while True:
        i = max(i + 1, int(np.searchsorted(t, t0 - 1e-9)))  # at least one sample on
        j = int(np.searchsorted(t, t[i] + EVAL_HORIZON - 1e-9)) if i <= b else b + 1
        if j > b:
            return out
        out.append((i, j))
        t0 = t[i] + stride


def build_windows(data: Data, horizon: float, stop_zone: float, holdout_every: int,
                  validate: tuple[bool, ...], past: float = PAST,
                  stride: float = EVAL_STRIDE) -> tuple[Windows, Windows]:
    """``(fit windows, evaluation windows)`` of all records (module docstring);
    ``validate[i]`` makes record ``i`` evaluation-only; ``past`` [s] of data before each
    prediction point estimate the evaluated model's state; an evaluation window starts every
    ``stride`` seconds of a held-out block."""
    fit: list[tuple] = []
    ev: list[tuple] = []
    block = max(horizon, EVAL_HORIZON)
    for i, rec in enumerate(data.records):
        g = int(data.first[i])
        kind = 1 if rec.arm_held else 0
        usable = usable_mask(rec, stop_zone)
        if not rec.has_alpha and not rec.arm_held:
            segs = segments(usable)
            if not segs or segs[0][0] != 0:
                continue
            a, b = segs[0]
            b = min(b, int(np.searchsorted(rec.t, SINGLE_MAX)) + 1)
            if b - a < 8:
                continue
            x0 = _start_state(rec, a, a, a + 1 if validate[i] else b)
            row = (g + a, b - a, g, kind, i, x0, 0)
            (ev if validate[i] else fit).append(row)
            continue
        n_block = 0
        for a, b in segments(usable):
            for ba, bb in _cut(rec.t, a, b, block):
                if rec.t[bb] - rec.t[ba] < MIN_FRACTION * horizon:
                    continue
                held_out = validate[i] or (holdout_every > 0
                                           and n_block % holdout_every == holdout_every - 1)
                n_block += 1
                if not held_out:
                    for wa, wb in _cut(rec.t, ba, bb + 1, horizon):
                        if rec.t[wb] - rec.t[wa] >= MIN_FRACTION * horizon:
                            fit.append((g + wa, wb - wa + 1, g, kind, i,
                                        _start_state(rec, wa, a, b), 0))
                    continue
                for wa, wb in _eval_starts(rec.t, ba, min(bb, b - 1), stride):
                    pa = max(a, int(np.searchsorted(rec.t, rec.t[wa] - past - 1e-9)))
                    if (rec.t[wb] - rec.t[wa] < 0.999 * EVAL_HORIZON
                            or rec.t[wa] - rec.t[pa] < 0.8 * past):
                        continue
                    ev.append((g + pa, wb - pa + 1, g, kind, i,
                               _start_state(rec, pa, pa, wa + 1), wa - pa))
    return _windows(fit), _windows(ev)


def _windows(rows: list[tuple]) -> Windows:
    if not rows:
        z = np.zeros(0, dtype=np.int64)
        return Windows(z, z, z, z, z, np.zeros((0, 4)), z)
    cols = list(zip(*rows, strict=True))
    return Windows(*(np.asarray(c, dtype=np.int64) for c in cols[:5]),
                   x0=np.asarray(cols[5], dtype=float), past=np.asarray(cols[6], dtype=np.int64))


# ---- predictions ------------------------------------------------------------------------------
class Predictor:
    """Predictions of a set of windows for given parameter values (dicts of name -> value:
    every :class:`~furuta.plant.params.Params` field plus :data:`EXTRA`)."""

    def __init__(self, data: Data, windows: Windows, plant: str):
        self.data = data
        self.w = windows
        self.plant = plant
        self.substeps = 1

    def plant_rows(self, values: dict) -> np.ndarray:
        """``(2, N_PLANT)``: the plant of ``values`` with a free arm, and with the arm held."""
        base = plant_array(Params(), self.plant)
        for name, v in values.items():
            if name in FIELDS:
                base[getattr(PLANT.at, name)] = v
        base[VMAX] = 1e9  # the logged voltage is what reached the motor: no second limit
        held = base.copy()
        held[JR] = HELD_INERTIA
        return np.stack([base, held])

    def stiff_substeps(self, values: dict) -> int:
        """RK4 steps per hold interval that keep the smooth Coulomb law stable (the slope
        ``tau_c / v_coulomb`` of a joint over its inertia, times the step, at most 1)."""
        p = self.plant_rows(values)[0]
        m22 = p[PLANT.at.Jp] + 0.25 * p[MP] * p[PLANT.at.Lp] ** 2
        m12 = 0.5 * p[MP] * p[PLANT.at.Lp] * p[LR]
        m11 = p[JR] + p[PLANT.at.Jm] + p[MP] * p[LR] ** 2
        j_arm = m11 - m12 * m12 / m22
        j_pend = m22 - m12 * m12 / m11
        rate = max(p[TAU_CR] / (p[VCOUL] * j_arm), p[TAU_CP] / (p[VCOUL] * j_pend))
        h = float(np.max(self.data.hold)) if len(self.data.hold) else 0.0
        return max(1, int(math.ceil(h * rate / STIFF_STEP)))

    def predict(self, value_sets: list[dict], x0: np.ndarray | None = None) -> np.ndarray:
        """``(S, total, 2)`` predicted angles (with each set's ``alpha_offset`` added) for the
        value sets, all with the same start states ``x0`` (default: the windows' own)."""
        w = self.w
        out = np.zeros((len(value_sets), w.total, 2))
        if not len(w):
            return out
        plants = np.stack([self.plant_rows(v) for v in value_sets])
        delays = np.array([float(v.get("delay", 0.0)) for v in value_sets])
        self.substeps = max(self.substeps, max(self.stiff_substeps(v) for v in value_sets))
        subs = np.full(len(value_sets), self.substeps, dtype=np.int64)
        x0 = w.x0 if x0 is None else x0
        predict_all(plants, delays, subs, w.kind, np.ascontiguousarray(x0), w.start,
                    w.length, w.lo, w.offset, self.data.volts, self.data.hold, out)
        for s, v in enumerate(value_sets):
            off = float(v.get("alpha_offset", 0.0))
            if off:
                out[s, :, 1] += off
        return out

    def shifted_x0(self, alpha_offset: float) -> np.ndarray:
        """Start states with the pendulum encoder's zero moved by ``alpha_offset``."""
        x0 = self.w.x0.copy()
        x0[:, 1] -= alpha_offset
        return x0

    def measured(self) -> np.ndarray:
        """``(total, 2)`` measured angles at the windows' samples (``nan``: not measured)."""
        w = self.w
        idx = np.concatenate([np.arange(s, s + n) for s, n in zip(w.start, w.length,
                                                                  strict=True)]) \
            if len(w) else np.zeros(0, dtype=np.int64)
        m = self.data.angles[idx].copy()
        held = np.repeat(w.kind == 1, w.length)
        m[held, 0] = np.nan
        return m

    def lead_rows(self, lead: float) -> np.ndarray:
        """Row of each window ``lead`` seconds after the end of its past (-1: too short)."""
        w = self.w
        out = np.full(len(w), -1, dtype=np.int64)
        t = self.data.t
        for i in range(len(w)):
            s, n, p = int(w.start[i]), int(w.length[i]), int(w.past[i])
            t0 = t[s + p]
            j = p + int(np.argmin(np.abs(t[s + p:s + n] - t0 - lead)))
            if abs(t[s + j] - t0 - lead) <= 0.51 * self.data.hold[s]:
                out[i] = w.offset[i] + j
        return out
