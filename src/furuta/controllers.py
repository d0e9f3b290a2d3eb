r"""Controllers: feedback linearization (eq. 2), TECS swing-up (22)/(25), LQR balance,
Åström-Furuta and Quanser energy swing-up, and the supervisor that switches between them.

Design
------
Each law is a small numba function of the *measurement* ``y = [theta, alpha, theta', alpha']``
and of the controller's own nominal model ``pm`` (a plant array, :mod:`furuta.model`).  A
controller configuration is packed into one flat float64 array (layout ``C_*`` below) so that
the readable Python loop, the compiled single run and the parallel batch kernel all execute the
very same :func:`control_step`.  The Python classes (:class:`TECS`, :class:`AstromFuruta`,
:class:`QuanserEnergy`, :class:`LQR`, :class:`Supervisor`) are small, composable descriptions
that validate their gains and :meth:`pack` themselves; none re-implements a law.

Feedback linearization
----------------------
Eq. (2) is not re-typed: it is computed from the model's own mass matrix and bias terms.  Asking
for ``theta'' = V̄m + (Lp/2Lr) sin(a) theta'^2`` (second line of (3)), the pendulum equation of
the model gives ``alpha''``, the arm equation the torque, and the motor law the voltage:

    a''  = -(m12 theta''_d + h2 + dV/da + f2) / m22
    tau  = m11 theta''_d + m12 a'' + h1 + dV/dtheta + f1
    V    = Rm tau / kt + km theta'

On the ``paper`` model with no damping this equals eq. (2) term by term once the printed
``sin(a) a^2`` is read as ``sin(a) a'^2`` (``tests/test_feedback_linearization.py``), and the
closed loop is exactly (3).  By default the controller's model has the damping of eq. (2), i.e.
none (``compensate_damping=False``), as in the paper.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import tecs as _tecs
from .model import (
    DP,
    DR,
    JIT,
    JIT_INLINE,
    JP,
    JR,
    KM,
    KT,
    LP,
    LR,
    MP,
    N_PLANT,
    RM,
    TAU_CP,
    TAU_CR,
    G,
    bias_forces_sc,
    friction_forces,
    linearize,
    mass_matrix_sc,
    pendulum_energy,
    potential_forces_sc,
    wrap,
)

# ---- packed controller layout ----------------------------------------------------------------
(C_SWING, C_BALANCE, C_VCONST, C_KAPPA, C_KTHETA, C_AF_K, C_AF_N, C_AF_KP, C_AF_KD,
 C_Q_KE, C_Q_UMAX, C_Q_ER, C_KICK_V, C_KICK_T, C_K0, C_K1, C_K2, C_K3, C_CATCH, C_RELEASE,
 C_ARM_LIMIT, C_Q_KP, C_Q_KD) = range(23)
C_MODEL = 23
N_CTRL = C_MODEL + N_PLANT

SWING_NONE, SWING_TECS, SWING_ASTROM, SWING_QUANSER = 0, 1, 2, 3
BAL_OFF, BAL_LQR, BAL_ALWAYS = 0, 1, 2

# modes recorded per sample
MODE_SWING, MODE_BALANCE, MODE_KICK, MODE_STOPPED = 0, 1, 2, 3
MODE_NAMES = {MODE_SWING: "swing", MODE_BALANCE: "balance", MODE_KICK: "kick",
              MODE_STOPPED: "stopped"}

# controller state (per run)
CS_MODE, CS_STOPPED, N_CSTATE = 0, 1, 2


# ---- laws (numba) ----------------------------------------------------------------------------
@njit(**JIT_INLINE)
def fl_voltage(y, vbar, pm):
    """Linearizing feedback (2): the voltage that makes the model obey (3) for input ``vbar``."""
    s = np.sin(y[1])
    thdd = vbar + pm[LP] / (2.0 * pm[LR]) * s * y[2] * y[2]
    return _computed_torque(y, thdd, s, np.cos(y[1]), pm)


@njit(**JIT_INLINE)
def fl_voltage_for_accel(y, thdd, pm):
    """Computed-torque voltage that gives the model an arm acceleration ``thdd`` (from eq. 1)."""
    return _computed_torque(y, thdd, np.sin(y[1]), np.cos(y[1]), pm)


@njit(**JIT_INLINE)
def _computed_torque(y, thdd, s, c, pm):
    theta, theta_dot, alpha_dot = y[0], y[2], y[3]
    m11, m12, m22 = mass_matrix_sc(s, c, pm)
    h1, h2 = bias_forces_sc(s, c, theta_dot, alpha_dot, pm)
    v1, v2 = potential_forces_sc(theta, s, pm)
    f1, f2 = friction_forces(theta_dot, alpha_dot, pm)
    aldd = -(m12 * thdd + h2 + v2 + f2) / m22
    tau = m11 * thdd + m12 * aldd + h1 + v1 + f1
    return pm[RM] * tau / pm[KT] + pm[KM] * theta_dot


@njit(**JIT_INLINE)
def sign_nonzero(v):
    """``sign`` with ``sign(0) = +1``, so an energy law also acts on a pendulum at rest."""
    return 1.0 if v >= 0.0 else -1.0


@njit(**JIT_INLINE)
def astrom_accel(y, k, n, pm):
    """Åström-Furuta (2000) pivot acceleration ``sat_{n g}(k e sign(a' cos a))`` [m/s^2].

    ``e = (E - E_up) / (m g l)`` is the pendulum energy about its pivot, normalised by
    ``m g l = Mp g Lp / 2`` and zero upright at rest (-2 hanging at rest).  With ``alpha = 0``
    down, ``dE/dt = -(Mp Lp / 2) a' cos(a) Lr theta''`` along eq. (1) (neglecting the
    ``theta'^2`` term), so this sign drives ``e`` to zero.
    """
    mgl = 0.5 * pm[MP] * pm[G] * pm[LP]
    e = (pendulum_energy(y[1], y[3], pm) - 2.0 * mgl) / mgl
    u = k * e * sign_nonzero(y[3] * np.cos(y[1]))
    lim = n * pm[G]
    return min(max(u, -lim), lim)


@njit(**JIT_INLINE)
def quanser_accel(y, ke, umax, er_factor, pm):
    """Quanser courseware energy law ``sat_umax(ke (E - Er) sign(a' cos a))`` [m/s^2].

    ``E = 1/2 Jp a'^2 + 1/2 Mp g Lp (1 - cos a)`` [J] is the courseware's energy measure: its
    kinetic term uses the pendulum's *centroidal* inertia ``Jp``, not the inertia about the
    pivot ``Jp + Mp Lp^2/4`` (:func:`furuta.model.pendulum_energy`), as in the courseware code
    transcribed in BlueRiverTech/quanser-openai-driver (``gym_brt/control/control.py``).
    ``Er = er_factor * Mp g Lp``; the courseware's ``Er = 30 mJ`` is ``er_factor = 0.988``.
    """
    e = 0.5 * pm[JP] * y[3] * y[3] + pendulum_energy(y[1], 0.0, pm)
    er = er_factor * pm[MP] * pm[G] * pm[LP]
    u = ke * (e - er) * sign_nonzero(y[3] * np.cos(y[1]))
    return min(max(u, -umax), umax)


@njit(**JIT_INLINE)
def quanser_voltage(u, pm):
    """Courseware conversion of a pivot acceleration to volts: ``tau = mr Lr u``, ``V = Rm tau/kt``.

    ``mr = 12 Jr / Lr^2`` is the arm mass implied by ``Jr = mr Lr^2 / 12``.
    """
    mr = 12.0 * pm[JR] / pm[LR] ** 2
    return pm[RM] * mr * pm[LR] * u / pm[KT]


@njit(**JIT_INLINE)
def lqr_voltage(y, c):
    """``V = -K [theta, wrap(alpha - pi), theta', alpha']`` about the upright equilibrium."""
    return -(c[C_K0] * y[0] + c[C_K1] * wrap(y[1] - np.pi) + c[C_K2] * y[2] + c[C_K3] * y[3])


@njit(**JIT_INLINE)
def swing_voltage(y, c, pm):
    """Voltage of the configured swing-up law (or the constant voltage for ``none``)."""
    kind = c[C_SWING]
    if kind == SWING_TECS:
        vbar = _tecs.tecs_vbar(y[1], y[2], c[C_KAPPA], c[C_KTHETA], pm)
        return fl_voltage(y, vbar, pm)
    if kind == SWING_ASTROM:
        a = astrom_accel(y, c[C_AF_K], c[C_AF_N], pm) - c[C_AF_KP] * y[0] - c[C_AF_KD] * y[2]
        return fl_voltage_for_accel(y, a / pm[LR], pm)
    if kind == SWING_QUANSER:
        u = quanser_accel(y, c[C_Q_KE], c[C_Q_UMAX], c[C_Q_ER], pm) - c[C_Q_KP] * y[0] \
            - c[C_Q_KD] * y[2]
        return quanser_voltage(u, pm)
    return c[C_VCONST]


#: controller state at the start of a run: (mode, stopped)
CSTATE0 = (float(MODE_SWING), 0.0)


@njit(**JIT_INLINE)
def supervise(c, pm, cstate, t, y):
    """Supervisor: one controller evaluation, ``(voltage_command, mode, new_cstate)``.

    ``c`` is the packed configuration, ``pm`` its model part ``c[C_MODEL:]``, ``cstate`` the
    state ``(mode, stopped)`` (:data:`CSTATE0` at the start).  Order of precedence: a latched
    safety stop (``|theta| > arm_limit``: 0 V for the rest of the run); the start-up kick
    (``t < kick_T``); balance (entered when ``|wrap(alpha - pi)| < catch``, left again when it
    exceeds ``release`` if ``release > 0``); otherwise the swing-up law.
    """
    mode_state, stopped = cstate
    if stopped != 0.0:
        return 0.0, MODE_STOPPED, cstate
    if c[C_ARM_LIMIT] > 0.0 and abs(y[0]) > c[C_ARM_LIMIT]:
        return 0.0, MODE_STOPPED, (mode_state, 1.0)
    bal = c[C_BALANCE]
    if bal == BAL_ALWAYS:
        return lqr_voltage(y, c), MODE_BALANCE, cstate
    if t < c[C_KICK_T]:
        return c[C_KICK_V], MODE_KICK, cstate
    if bal == BAL_LQR:
        err = abs(wrap(y[1] - np.pi))
        if mode_state == MODE_BALANCE:
            if c[C_RELEASE] > 0.0 and err > c[C_RELEASE]:
                mode_state = float(MODE_SWING)
        elif err < c[C_CATCH]:
            mode_state = float(MODE_BALANCE)
        if mode_state == MODE_BALANCE:
            return lqr_voltage(y, c), MODE_BALANCE, (mode_state, stopped)
    return swing_voltage(y, c, pm), MODE_SWING, (float(MODE_SWING), stopped)


@njit(**JIT)
def control_step(c, cs, t, y):
    """Array form of :func:`supervise`: controller state in ``cs = [mode, stopped]``;
    returns ``(voltage_command, mode)``."""
    v, mode, (cs[CS_MODE], cs[CS_STOPPED]) = supervise(c, c[C_MODEL:], (cs[CS_MODE],
                                                                         cs[CS_STOPPED]), t, y)
    return v, mode


# ---- Python descriptions ---------------------------------------------------------------------
class ControllerError(ValueError):
    """A controller cannot be built with the given gains or model."""


def _finite(name: str, v: float) -> float:
    v = float(v)
    if not math.isfinite(v):
        raise ControllerError(f"{name} must be finite, got {v}")
    return v


@dataclass(frozen=True, kw_only=True)
class TECS:
    """TECS swing-up, eq. (25): ``V̄m = kappa (g/Lr) cos a sin a/(1+cos^2 a) - k_theta theta'``.

    ``kappa`` is the printed kappa.  The defaults are the paper's Figs. 6-8 magnitudes with the
    sign that pumps energy on model (1) (``kappa = -1.5``); the printed ``+1.5`` removes energy
    when ``k_theta > 0`` (docs/sign-of-kappa.md).
    """

    kappa: float = -1.5
    k_theta: float = 49.5

    def __post_init__(self) -> None:
        _finite("kappa", self.kappa)
        _finite("k_theta", self.k_theta)
        if self.k_theta < 0:
            raise ControllerError(f"k_theta must be >= 0, got {self.k_theta}")

    def pack(self, c: np.ndarray) -> None:
        c[C_SWING] = SWING_TECS
        c[C_KAPPA] = self.kappa
        c[C_KTHETA] = self.k_theta


@dataclass(frozen=True, kw_only=True)
class AstromFuruta:
    """Åström-Furuta energy swing-up realised through the linearizing feedback.

    Pivot acceleration ``u = sat_{n g}(k e sign(a' cos a)) - k_p theta - k_d theta'`` [m/s^2],
    commanded as ``theta'' = u / Lr``.  The arm terms keep the base bounded (the original law
    ignores the arm); set them to 0 for the law as published.

    Defaults (docs/controllers.md): ``n = 0.2`` caps the pump at 0.2 g, so a saturated half
    swing moves the arm about 1 rad instead of 5; ``k_p = 2.5``, ``k_d = 0.4`` make the arm a
    loop of 5.4 rad/s (half the pendulum frequency) with damping 0.43; ``k = 50`` keeps the law
    bang-bang until ``|e| < n g / k = 0.04``.  The old ``k = 20, n = 1`` ran into the arm limit.
    """

    k: float = 50.0
    n: float = 0.2
    k_p: float = 2.5
    k_d: float = 0.4

    def __post_init__(self) -> None:
        for name in ("k", "n", "k_p", "k_d"):
            if _finite(name, getattr(self, name)) < 0:
                raise ControllerError(f"Astrom-Furuta gain {name} must be >= 0")
        if self.n <= 0:
            raise ControllerError("Astrom-Furuta saturation n must be > 0")

    def pack(self, c: np.ndarray) -> None:
        c[C_SWING] = SWING_ASTROM
        c[C_AF_K], c[C_AF_N], c[C_AF_KP], c[C_AF_KD] = self.k, self.n, self.k_p, self.k_d


@dataclass(frozen=True, kw_only=True)
class QuanserEnergy:
    """Quanser courseware swing-up ``u = sat_umax(ke (E - Er) sign(a' cos a)) - k_p theta -
    k_d theta'`` [m/s^2], volts by the courseware conversion ``V = Rm mr Lr u / kt``.

    ``E`` is the courseware's energy measure (:func:`quanser_accel`).  ``ke = 50`` (m/s^2)/J and
    ``u_max = 6`` m/s^2 are the QUBE-Servo 2 courseware values, ``Er`` is slightly above the
    upright energy (``er_factor = 1.05``).  The arm terms are this project's addition (the
    courseware law has none and its arm runs into the 135 deg limit on this model, because the
    conversion gives 2-7x the commanded pivot acceleration); ``k_p = k_d = 0`` is the published
    law.  They are soft on purpose: any arm damping in volts also damps the pendulum
    (``k_d = 0.05`` already prevents the swing-up).  See docs/controllers.md.
    """

    ke: float = 50.0
    u_max: float = 6.0
    er_factor: float = 1.05
    k_p: float = 0.5
    k_d: float = 0.02

    def __post_init__(self) -> None:
        for name in ("ke", "u_max", "er_factor"):
            if _finite(name, getattr(self, name)) <= 0:
                raise ControllerError(f"Quanser swing-up {name} must be > 0")
        for name in ("k_p", "k_d"):
            if _finite(name, getattr(self, name)) < 0:
                raise ControllerError(f"Quanser swing-up arm gain {name} must be >= 0")

    def pack(self, c: np.ndarray) -> None:
        c[C_SWING] = SWING_QUANSER
        c[C_Q_KE], c[C_Q_UMAX], c[C_Q_ER] = self.ke, self.u_max, self.er_factor
        c[C_Q_KP], c[C_Q_KD] = self.k_p, self.k_d


@dataclass(frozen=True, kw_only=True)
class Constant:
    """Open loop: a constant voltage (``--controller none``)."""

    voltage: float = 0.0

    def __post_init__(self) -> None:
        _finite("voltage", self.voltage)

    def pack(self, c: np.ndarray) -> None:
        c[C_SWING] = SWING_NONE
        c[C_VCONST] = self.voltage


DEFAULT_Q = (5.0, 1.0, 1.0, 1.0)
DEFAULT_R = 1.0


@dataclass(frozen=True)
class LQR:
    """State feedback ``V = -K [theta, wrap(alpha-pi), theta', alpha']`` about upright."""

    K: tuple[float, float, float, float]
    Q: tuple[float, ...] = field(default=DEFAULT_Q)
    R: float = DEFAULT_R
    eigenvalues: tuple[complex, ...] = ()

    @classmethod
    def design(cls, plant: np.ndarray, Q=DEFAULT_Q, R: float = DEFAULT_R) -> LQR:
        """LQR from the exact linearization of ``plant`` at upright (python-control ``lqr``).

        ``Q`` is the diagonal (or a full 4x4) state weight on ``[theta, alpha-pi, theta', alpha']``
        in rad and rad/s; ``R`` the weight on volts.  Raises :class:`ControllerError` when the
        Riccati equation has no stabilising solution.
        """
        import control

        Qm = np.diag(np.asarray(Q, float)) if np.ndim(Q) == 1 else np.asarray(Q, float)
        if Qm.shape != (4, 4) or not np.all(np.isfinite(Qm)):
            raise ControllerError("LQR Q must be 4 finite diagonal entries or a 4x4 matrix")
        if not (math.isfinite(R) and R > 0):
            raise ControllerError(f"LQR R must be > 0, got {R}")
        if np.any(np.linalg.eigvalsh(0.5 * (Qm + Qm.T)) < -1e-12):
            raise ControllerError("LQR Q must be positive semidefinite")
        A, B = linearize(plant, [0.0, np.pi, 0.0, 0.0])
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise ControllerError("LQR design failed: the linearization at upright is not finite")
        # PBH test: every mode with Re >= 0 must be reachable from the voltage
        for lam in np.linalg.eigvals(A):
            if lam.real >= -1e-12:
                pbh = np.hstack([A - lam * np.eye(4), B])
                if np.linalg.matrix_rank(pbh, tol=1e-9 * max(1.0, np.abs(pbh).max())) < 4:
                    raise ControllerError(
                        "LQR design failed: the linearized plant is not stabilizable at upright "
                        f"(the mode at {lam.real:.4g}{lam.imag:+.4g}j cannot be reached by V)")
        try:
            K, _, E = control.lqr(A, B, Qm, np.array([[R]]))
        except Exception as exc:  # python-control raises several types
            raise ControllerError(f"LQR design failed: {exc}") from None
        K = np.asarray(K).ravel()
        return cls(K=tuple(float(k) for k in K), Q=tuple(np.diag(Qm)), R=float(R),
                   eigenvalues=tuple(complex(e) for e in np.asarray(E).ravel()))

    def pack(self, c: np.ndarray) -> None:
        if len(self.K) != 4 or not all(math.isfinite(k) for k in self.K):
            raise ControllerError("LQR gain K must have 4 finite entries")
        c[C_K0], c[C_K1], c[C_K2], c[C_K3] = self.K


Swing = TECS | AstromFuruta | QuanserEnergy | Constant


@dataclass(frozen=True, kw_only=True)
class Supervisor:
    """Hybrid controller: swing-up law, then LQR once ``|wrap(alpha - pi)| < catch``.

    ``release > catch`` re-enables the swing-up when the pendulum falls (0 disables the
    fall-back).  ``arm_limit`` (rad, default 135 deg, the QUBE cable limit; 0 disables) latches
    a 0 V safety stop.  ``kick_voltage`` for ``kick_time`` seconds starts a pendulum at rest.
    ``balance`` is an :class:`LQR`, or ``None`` for swing-up only; with ``swing=None`` the LQR
    acts all the time.
    """

    swing: Swing | None
    balance: LQR | None
    catch: float = 0.2
    release: float = 0.0
    arm_limit: float = math.radians(135.0)
    kick_voltage: float = 0.0
    kick_time: float = 0.0

    def __post_init__(self) -> None:
        for name in ("catch", "release", "arm_limit", "kick_voltage", "kick_time"):
            _finite(name, getattr(self, name))
        if not 0 < self.catch < math.pi:
            raise ControllerError(f"catch threshold must be in (0, pi) rad, got {self.catch}")
        if self.release and self.release <= self.catch:
            raise ControllerError("release threshold must exceed the catch threshold (or be 0)")
        if self.arm_limit < 0 or self.kick_time < 0:
            raise ControllerError("arm_limit and kick_time must be >= 0")
        if self.swing is None and self.balance is None:
            raise ControllerError("a supervisor needs a swing-up or a balance controller")

    def pack(self, model: np.ndarray) -> np.ndarray:
        """The flat array read by :func:`control_step`; ``model`` is the controller's model."""
        c = np.zeros(N_CTRL)
        if self.swing is not None:
            self.swing.pack(c)
        if self.balance is not None:
            self.balance.pack(c)
            c[C_BALANCE] = BAL_LQR if self.swing is not None else BAL_ALWAYS
        c[C_CATCH], c[C_RELEASE], c[C_ARM_LIMIT] = self.catch, self.release, self.arm_limit
        c[C_KICK_V], c[C_KICK_T] = self.kick_voltage, self.kick_time
        c[C_MODEL:] = model
        return c


def fl_dp_params(nominal, fl_dp: float | None, compensate_damping: bool):
    """``--fl-dp`` (the robust TECS variant, docs/robustness.md): the controller's parameters
    get the pendulum damping ``fl_dp`` and its linearization cancels the damping.  Returns
    ``(params, compensate_damping)``; ``fl_dp=None`` changes nothing."""
    if fl_dp is None:
        return nominal, compensate_damping
    if not (math.isfinite(fl_dp) and fl_dp >= 0):
        raise ControllerError(f"--fl-dp must be >= 0, got {fl_dp:g}")
    return nominal.with_(Dp=fl_dp), True


def controller_model(plant: np.ndarray, compensate_damping: bool = False) -> np.ndarray:
    """The controller's copy of a model: eq. (2) knows no friction unless asked to."""
    pm = plant.copy()
    if not compensate_damping:
        pm[DR] = pm[DP] = pm[TAU_CR] = pm[TAU_CP] = 0.0
    return pm


__all__ = [
    "TECS", "AstromFuruta", "QuanserEnergy", "Constant", "LQR", "Supervisor", "ControllerError",
    "control_step", "fl_voltage", "fl_voltage_for_accel", "controller_model", "MODE_NAMES",
]
