"""The search space of ``furuta tune``: which gains are searched, over which range, on which
scale, and the map between a gain's value and its normalised coordinate in ``[0, 1]``.

A gain's default search range comes from its declaration (``gain(..., search=(lo, hi))``,
:mod:`furuta.control.gains`); the built-in laws' ranges are listed in :data:`SEARCH_RANGES`
until their modules declare them (an edit of a compiled module recompiles every kernel, so
they are kept here).  Each range lies inside the gain's declared
bounds (``tests/test_tune.py`` checks it), and ``--param KEY=LO:HI`` may narrow or replace it
within the same bounds.

A range whose ends have the same sign and differ by a factor of 10 or more is searched on a
log scale (a gain such as ``k_theta`` or ``fl_dp`` spans decades); otherwise on a linear one.
CMA-ES works in the normalised coordinates, where each range is ``[0, 1]``, so that one step
size fits every gain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from furuta.control.gains import GainInfo
from furuta.control.gainset import (  # noqa: F401  (FL_DP_INFO: re-exported)
    FL_DP,
    FL_DP_INFO,
    gain_info,
)
from furuta.control.registry import (
    CONTROLLERS,
    GAINS,
    effective_gains,
    gains_used_by,
    hands_over,
    is_python,
    planned,
    reads_damping,
)

#: default search ranges of the built-in gains, by key (see the module docstring); each inside
#: the gain's declared bounds.  Gains not listed (release, the arm limit, the kick, lqr_r, the
#: constant voltage) are searched only when asked with ``--param``.
SEARCH_RANGES: dict[str, tuple[float, float]] = {
    # TECS, law (25): the sign of kappa that pumps on eq. (1) (docs/sign-of-kappa.md), from a
    # third to 20 times the paper's magnitude (tuned values reached -8, an earlier end of this
    # range, on both sets; with this one -17 on the measured set and -27 on v1: docs/tuning.md);
    # k_theta around the paper's 49.5
    "kappa": (-30.0, -0.5),
    "k_theta": (10.0, 300.0),
    # Astrom-Furuta: around this project's tuning (docs/controllers.md)
    "af_k": (5.0, 500.0),
    "af_n": (0.05, 1.0),
    "af_kp": (0.0, 10.0),
    "af_kd": (0.0, 2.0),
    # Quanser's courseware law
    "q_ke": (5.0, 500.0),
    "q_umax": (1.0, 20.0),
    "q_er": (0.9, 1.3),
    "q_kp": (0.0, 5.0),
    "q_kd": (0.0, 0.5),
    # the energy-targeted TECS (docs/tecs-energy.md, section 8): around the plateaus its grids
    # found, wide enough to leave them
    "te_kappa": (-30.0, -0.5),
    "te_k_theta": (10.0, 300.0),
    "te_ke": (1.0, 32.0),
    "te_wmax": (2.0, 14.0),
    "te_er": (0.95, 1.2),
    "te_dp": (1e-6, 1e-3),
    "te_lam": (0.0, 10.0),
    "te_tau": (0.0, 0.05),
    # the supervisor's hand-over to the LQR: inside the LQR's region of attraction
    "catch": (0.1, 1.0),
}

#: a range is searched on a log scale when its ends have one sign and a ratio of at least this
LOG_RATIO = 10.0


class TuneError(ValueError):
    """A tuning run cannot be defined as asked (one line for the command line)."""


@dataclass(frozen=True)
class Dim:
    """One searched quantity: its key, its range ``[lo, hi]`` and its scale."""

    name: str
    lo: float
    hi: float
    log: bool

    def value(self, u: float) -> float:
        """The value at normalised coordinate ``u`` in ``[0, 1]`` (clipped to it; the ends
        are the range's ends exactly)."""
        u = float(u)
        if u <= 0.0:
            return self.lo
        if u >= 1.0:
            return self.hi
        if self.log:
            s = -1.0 if self.lo < 0 else 1.0
            a, b = math.log(abs(self.lo)), math.log(abs(self.hi))
            v = s * math.exp(a + u * (b - a))
        else:
            v = self.lo + u * (self.hi - self.lo)
        return min(self.hi, max(self.lo, v))

    def unit(self, value: float) -> float:
        """The normalised coordinate of ``value`` (inverse of :meth:`value`)."""
        if self.log:
            a, b = math.log(abs(self.lo)), math.log(abs(self.hi))
            return (math.log(abs(value)) - a) / (b - a)
        return (value - self.lo) / (self.hi - self.lo)

    def contains(self, value) -> bool:
        return value is not None and self.lo <= value <= self.hi

    def to_dict(self) -> dict:
        return {"name": self.name, "lo": self.lo, "hi": self.hi, "log": self.log}


def auto_log(lo: float, hi: float) -> bool:
    """Whether ``[lo, hi]`` is searched on a log scale (one sign, a ratio of 10 or more)."""
    if lo == 0 or hi == 0 or (lo < 0) != (hi < 0):
        return False
    return max(abs(lo), abs(hi)) / min(abs(lo), abs(hi)) >= LOG_RATIO


def default_range(key: str) -> tuple[float, float] | None:
    """The declared search range of ``key`` (its own declaration first, then
    :data:`SEARCH_RANGES`), or None."""
    info = gain_info(key)
    return info.search or SEARCH_RANGES.get(key)


def tunable_keys(name: str) -> tuple[str, ...]:
    """Every key that ``--param`` may search for controller ``name``: the gains that change
    what it does (:func:`~furuta.control.registry.effective_gains`) less the arm limit (a
    safety stop, not a tuning knob) and, without a hand-over to the LQR, the catch threshold
    (it would set only when a run counts as caught, the objective itself), and ``fl_dp`` when
    it changes the controller (a feedback linearization or an LQR design)."""
    used = effective_gains(name) - {"arm_limit"} - (set() if hands_over(name) else {"catch"})
    keys = [k for k in gains_used_by(name) if k in used]
    return (*keys, *((FL_DP,) if reads_damping(name) else ()))


def _check_end(info: GainInfo, v: float, name: str, spec: str) -> None:
    lo_bad = info.lo is not None and (v < info.lo or (info.lo_open and v == info.lo))
    hi_bad = info.hi is not None and (v > info.hi or (info.hi_open and v == info.hi))
    if lo_bad or hi_bad:
        raise TuneError(f"--param {spec}: {name} must be {info.bounds_text()} (its declared "
                        f"bounds), got {v:g}")


def parse_param(spec: str) -> tuple[str, float, float, bool | None]:
    """``NAME=LO:HI`` or ``NAME=LO:HI:log`` / ``:lin`` -> ``(name, lo, hi, log or None)``."""
    name, eq, rest = spec.partition("=")
    name = name.strip()
    parts = [p.strip() for p in rest.split(":")]
    if not eq or not name or len(parts) not in (2, 3) or not all(parts):
        raise TuneError(f"--param expects NAME=LO:HI (or NAME=LO:HI:log), got {spec!r}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
    except ValueError:
        raise TuneError(f"--param {spec}: LO and HI must be numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise TuneError(f"--param {spec}: LO and HI must be finite")
    if not lo < hi:
        raise TuneError(f"--param {spec}: LO must be < HI")
    if not math.isfinite(hi - lo):
        raise TuneError(f"--param {spec}: HI - LO must be finite")
    scale = None
    if len(parts) == 3:
        if parts[2] not in ("log", "lin"):
            raise TuneError(f"--param {spec}: the scale is log or lin, got {parts[2]!r}")
        scale = parts[2] == "log"
        if scale and (lo <= 0 < hi or lo < 0 <= hi or lo == 0 or hi == 0):
            raise TuneError(f"--param {spec}: a log scale needs LO and HI of one sign, "
                            "neither 0")
    return name, lo, hi, scale


def check_tunable(controller: str) -> None:
    """Refuse a controller that tuning cannot run or has nothing to tune in (a
    :class:`TuneError` naming why): an unknown name, a Python controller (tuning runs in the
    compiled batch engine), a planned controller (its gains are its plan's)."""
    if controller not in CONTROLLERS:
        raise TuneError(f"unknown controller {controller!r}; choose from "
                        f"{', '.join(CONTROLLERS)}")
    if is_python(controller):
        raise TuneError(f"{controller} is a Python controller, and tuning runs in the compiled "
                        "batch engine, which cannot call Python: tune a compiled law")
    if planned(controller):
        raise TuneError(f"{controller} has no gains to tune: its gains come from its plan, "
                        "and its one option, --margin, is a plan solve of seconds per value; "
                        f"compare margins with furuta sweep --controller {controller} --param "
                        "margin=0.7:0.95:6 --mc 10 --samples 40, or tune another controller")


def search_space(controller: str, params: list[str] | tuple[str, ...] = (), *,
                 fl_dp: bool = False) -> tuple[Dim, ...]:
    """The dimensions searched for ``controller``: with ``params`` (``--param`` specs),
    exactly those; without, every gain it reads that declares a search range, and ``fl_dp``
    only if asked (``fl_dp=True``: the start gains compensate a damping already).  ``fl_dp``
    is not a gain like the others: any value of it switches the linearization's friction
    compensation on (the model's arm damping and dry friction too), so a search that starts
    without it cannot start "near" it.  Raises :class:`TuneError` naming the problem."""
    check_tunable(controller)
    keys = tunable_keys(controller)
    if not params:
        dims = []
        for k in keys:
            rng = default_range(k)
            if k == FL_DP and not fl_dp:
                continue
            if rng is not None:
                dims.append(Dim(k, rng[0], rng[1], auto_log(*rng)))
        if not dims:
            raise TuneError(f"--controller {controller} declares no gain with a search range: "
                            "give the ranges with --param NAME=LO:HI")
        return tuple(dims)
    dims, seen = [], set()
    for spec in params:
        name, lo, hi, scale = parse_param(spec)
        if name not in GAINS and name != FL_DP:
            raise TuneError(f"--param {spec}: {name!r} is not a controller gain; "
                            f"--controller {controller} reads {', '.join(keys)}")
        if name not in keys:
            raise TuneError(f"--param {spec}: --controller {controller} does not read {name} "
                            f"(it reads {', '.join(keys)})")
        if name in seen:
            raise TuneError(f"--param {name} is given twice: give each gain once")
        seen.add(name)
        info = gain_info(name)
        _check_end(info, lo, name, spec)
        _check_end(info, hi, name, spec)
        dims.append(Dim(name, lo, hi, auto_log(lo, hi) if scale is None else scale))
    return tuple(dims)
