"""What a run measures about itself, sample by sample, in a few floats (layout :data:`MET`).

Metrics (:data:`METRIC_KEYS`) are accumulated on line by one function
(:func:`metrics_update`) in every engine, so a batch of a million runs keeps only a few numbers
per run, and a stepped run, a single run and a batch run report the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from furuta._jit import JIT, JIT_INLINE_NORC
from furuta.control.supervisor import MODE_BALANCE, MODE_STOPPED, MODE_SWING
from furuta.layout import Layout
from furuta.plant.dynamics import wrap

# ---- metrics layout ----------------------------------------------------------------------------
#: the metrics a run accumulates, sample by sample
MET = Layout("metrics", ["caught", "last_bad", "max_theta", "peak_v", "sum_v2", "swings",
                         "last_sign", "status", "t_end", "stop_t", "div_t", "catches", "falls",
                         "prev_mode", ("x", 4), "catch_thr", "bal_tol"])
N_MET = MET.size
_M = MET.at
M_CAUGHT, M_LAST_BAD, M_MAX_TH, M_PEAK_V, M_SUM_V2, M_SWINGS, M_LAST_SIGN, M_STATUS = (
    _M.caught, _M.last_bad, _M.max_theta, _M.peak_v, _M.sum_v2, _M.swings, _M.last_sign,
    _M.status)
M_T_END, M_STOP_T, M_DIV_T, M_CATCHES, M_FALLS, M_PREV_MODE, M_CATCH_THR, M_BAL_TOL = (
    _M.t_end, _M.stop_t, _M.div_t, _M.catches, _M.falls, _M.prev_mode, _M.catch_thr, _M.bal_tol)
M_X0 = _M.x
STATUS_OK, STATUS_DIVERGED, STATUS_ARM_LIMIT = 0, 1, 2
STATUS_NAMES = {STATUS_OK: "ok", STATUS_DIVERGED: "diverged", STATUS_ARM_LIMIT: "arm_limit"}
RUNAWAY_SPEED = 1000.0  # rad/s: far above anything the 10 V motor can reach (about 240 rad/s)
BALANCE_TOL = 0.05  # rad: "balanced" = within this of upright for the whole last second
BALANCE_WINDOW = 1.0  # s
#: the largest |theta0|, |alpha0| [rad] a run may start from: far beyond any physical start, and
#: small enough that the angle wrapping of the metrics and the supervisor stays exact
START_ANGLE_MAX = 1000.0

METRIC_KEYS = ("status", "caught_at", "balanced", "max_abs_theta", "peak_abs_voltage",
               "rms_voltage", "energy_v2", "swings", "final_state", "t_end", "arm_limit_at",
               "diverged_at", "catches", "falls")


@njit(**JIT)
def metrics_init(met, catch):
    met[:] = 0.0
    met[M_CAUGHT] = np.nan
    met[M_LAST_BAD] = -np.inf
    met[M_STOP_T] = np.nan
    met[M_DIV_T] = np.nan
    met[M_PREV_MODE] = -1.0
    met[M_CATCH_THR] = catch
    met[M_BAL_TOL] = BALANCE_TOL


@njit(**JIT_INLINE_NORC)
def metrics_update(met, t, x, v, mode, h):
    """Accumulate the run's metrics with sample ``(t, x)``, applied voltage ``v`` held for ``h``."""
    err = abs(wrap(x[1] - np.pi))
    if np.isnan(met[M_CAUGHT]):
        if err < met[M_CATCH_THR]:
            met[M_CAUGHT] = t
        else:
            sgn = 1.0 if x[3] > 0.0 else (-1.0 if x[3] < 0.0 else 0.0)
            if sgn != 0.0:
                if met[M_LAST_SIGN] != 0.0 and sgn != met[M_LAST_SIGN]:
                    met[M_SWINGS] += 1.0
                met[M_LAST_SIGN] = sgn
    if err >= met[M_BAL_TOL]:
        met[M_LAST_BAD] = t
    met[M_MAX_TH] = max(met[M_MAX_TH], abs(x[0]))
    met[M_PEAK_V] = max(met[M_PEAK_V], abs(v))
    met[M_SUM_V2] += v * v * h
    if mode == MODE_BALANCE and met[M_PREV_MODE] != MODE_BALANCE:
        met[M_CATCHES] += 1.0
    if mode == MODE_SWING and met[M_PREV_MODE] == MODE_BALANCE:
        met[M_FALLS] += 1.0
    if mode == MODE_STOPPED and np.isnan(met[M_STOP_T]):
        met[M_STOP_T] = t
        met[M_STATUS] = STATUS_ARM_LIMIT
    met[M_PREV_MODE] = mode
    met[M_T_END] = t
    for i in range(4):
        met[M_X0 + i] = x[i]


@njit(**JIT_INLINE_NORC)
def check_divergence(x, t, met):
    """Mark the run diverged at ``t`` if the state is non-finite or runs away; ``True`` if fine."""
    if (np.isfinite(x[0]) and np.isfinite(x[1]) and abs(x[2]) < RUNAWAY_SPEED
            and abs(x[3]) < RUNAWAY_SPEED):
        return True
    met[M_STATUS] = STATUS_DIVERGED
    met[M_DIV_T] = t
    met[M_T_END] = t
    return False


class Metrics(dict):
    """The metrics of one run (:data:`METRIC_KEYS`): the JSON object the command line prints,
    readable by key or by attribute (``m["caught_at"] == m.caught_at``).

    ``status`` ("ok", "diverged", "arm_limit"); ``caught_at`` first sample within the catch
    threshold of upright [s] or None (always None for a diverged run); ``balanced`` within
    BALANCE_TOL of upright for the whole last BALANCE_WINDOW; ``max_abs_theta`` [rad];
    ``peak_abs_voltage``, ``rms_voltage`` [V]; ``energy_v2`` the integral of V^2 [V^2 s];
    ``swings`` sign changes of alpha' before the catch;
    ``final_state``; ``t_end`` [s]; ``arm_limit_at``, ``diverged_at`` [s] or None; ``catches``,
    ``falls`` (entries into and exits from balance).
    """

    __slots__ = ()

    def __getattr__(self, key: str):
        try:
            return self[key]
        except KeyError:
            raise AttributeError(key) from None


def metrics_dict(met) -> Metrics:
    """The metrics of one run (a :class:`Metrics` record of plain JSON-serialisable values)
    from its ``N_MET`` floats (an array, or a list of Python floats as ``tolist`` gives).
    Non-finite values become None (strict JSON has no inf or NaN).  Written for speed (a vector
    environment builds one record per episode's end): one dict display, no helper calls."""
    m = met.tolist() if isinstance(met, np.ndarray) else met
    t_end = m[M_T_END]
    status = STATUS_NAMES[int(m[M_STATUS])]
    sum_v2, caught, stop_t, div_t = m[M_SUM_V2], m[M_CAUGHT], m[M_STOP_T], m[M_DIV_T]
    rms = math.sqrt(sum_v2 / t_end) if t_end > 0 else 0.0
    finite = math.isfinite
    return Metrics({
        "status": status,
        # a diverged run's states are not physical (non-finite or faster than RUNAWAY_SPEED),
        # so nothing it passed through counts as a catch, not even an "upright" garbage start
        "caught_at": caught if status != "diverged" and finite(caught) else None,
        "balanced": (status == "ok" and t_end >= BALANCE_WINDOW
                     and m[M_LAST_BAD] <= t_end - BALANCE_WINDOW + 1e-9),
        "max_abs_theta": m[M_MAX_TH],
        "peak_abs_voltage": m[M_PEAK_V],
        # None only if V^2 overflowed (|V| > 1e154 on a diverging run)
        "rms_voltage": rms if finite(rms) else None,
        "energy_v2": sum_v2 if finite(sum_v2) else None,
        "swings": int(m[M_SWINGS]),
        "final_state": m[M_X0:M_X0 + 4],
        "t_end": t_end,
        "arm_limit_at": stop_t if finite(stop_t) else None,
        "diverged_at": div_t if finite(div_t) else None,
        "catches": int(m[M_CATCHES]),
        "falls": int(m[M_FALLS]),
    })


def check_initial_state(x0) -> None:
    """Refuse a start no run can take, with the bound in the message (:class:`ValueError`):
    4 finite numbers, angles within :data:`START_ANGLE_MAX`, speeds below
    :data:`RUNAWAY_SPEED` (a faster start is diverged at its first sample)."""
    names = ("theta0", "alpha0", "theta_dot0", "alpha_dot0")
    values = list(x0)
    if len(values) != 4:
        raise ValueError("the initial state has 4 components: theta alpha theta_dot alpha_dot")
    for i, (name, v) in enumerate(zip(names, values, strict=True)):
        v = float(v)
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")
        if i < 2 and abs(v) > START_ANGLE_MAX:
            raise ValueError(f"{name} must be in [-{START_ANGLE_MAX:g}, {START_ANGLE_MAX:g}] "
                             f"rad, got {v:g}")
        if i >= 2 and abs(v) >= RUNAWAY_SPEED:
            raise ValueError(f"{name} must be in (-{RUNAWAY_SPEED:g}, {RUNAWAY_SPEED:g}) rad/s "
                             f"(the runaway speed), got {v:g}")
