r"""Equations of motion of the Furuta pendulum: one Lagrangian, two plants, written once.

State ``x = [theta, alpha, theta_dot, alpha_dot]``; ``alpha = 0`` hanging down, ``alpha = pi``
upright; signs as in eq. (1) of the paper.  Seen from above, ``theta`` turns the arm about the
vertical motor axis; ``alpha`` turns the pendulum about the arm's axis::

            z (motor axis)
            |      arm (Lr)
            o-------------o pivot
           /             |\
      theta              | \  alpha (0 = hanging down)
                         |  \
                         pendulum (Lp, centre of mass at Lp/2)

Both plants come from the Lagrangian of an arm of inertia ``Jr (+ Jm)`` carrying a pendulum of
mass ``Mp``, length ``Lp`` and centroidal inertia ``Jp``:

.. math::

   M(\alpha) = \begin{bmatrix} J_r + J_m + M_p L_r^2 + b \sin^2\alpha &
                               \tfrac12 M_p L_p L_r \cos\alpha \\
                               \tfrac12 M_p L_p L_r \cos\alpha & J_p + \tfrac14 M_p L_p^2
               \end{bmatrix},
   \qquad V = \tfrac12 M_p L_p g (1 - \cos\alpha) + \tfrac12 k_c \theta^2

with ``b = Mp Lp^2/4`` for the ``paper`` plant (eq. 1 exactly: the workbook model in which the
pendulum's own inertia enters only its swing axis) and ``b = Mp Lp^2/4 + Jp`` for the ``rigid``
plant (a thin rod, whose inertia ``Jp sin^2 alpha`` about the vertical axis the arm also carries).
The Euler-Lagrange equations ``M q'' + h(q, q') + dV/dq = Q`` give the bias terms

    h1 = 2 b sin(a) cos(a) theta' alpha' - (Mp Lp Lr / 2) sin(a) alpha'^2
    h2 = - b sin(a) cos(a) theta'^2

which for ``b = Mp Lp^2/4`` are exactly the velocity terms of eq. (1).  The generalised forces are
the DC motor torque ``tau = kt (V - km theta')/Rm`` (eq. 1, right-hand side and back-EMF term),
viscous damping ``Dr``, ``Dp`` and, for hardware realism, smooth Coulomb friction
``tau_c tanh(w / v_coulomb)``.  ``tests/test_derivation.py`` re-derives all of this with sympy.

All functions here are numba-compiled with ``cache=True`` and are called unchanged by the
readable Python simulator, the compiled single run, the batch kernel, the controllers' model
(feedback linearization) and the linearization, so each term exists exactly once.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from furuta._jit import JIT, JIT_INLINE, JIT_LEAF
from furuta.layout import Layout
from furuta.plant.params import FIELDS, Params

# ---- parameter array layout: the Params fields in order, then the plant structure -----------
#: the plant array of compiled code: every :class:`~furuta.plant.params.Params` field, then
#: ``rigid`` (0.0 = eq. (1), 1.0 = rigid body)
PLANT = Layout("plant", [*FIELDS, "rigid"])
N_PLANT = PLANT.size
_P = PLANT.at
MP, LP, LR, JP, JR, RM, KT, KM, G = _P.Mp, _P.Lp, _P.Lr, _P.Jp, _P.Jr, _P.Rm, _P.kt, _P.km, _P.g
DR, DP, VMAX, JM, TAU_CR, TAU_CP = _P.Dr, _P.Dp, _P.v_max, _P.Jm, _P.tau_cr, _P.tau_cp
KCABLE, DEADBAND, VCOUL, RIGID = _P.k_cable, _P.deadband, _P.v_coulomb, _P.rigid

# ---- state indices ---------------------------------------------------------------------------
THETA, ALPHA, THETA_DOT, ALPHA_DOT = 0, 1, 2, 3

#: plant structures and their ``rigid`` flag
PLANTS = {"paper": 0.0, "rigid": 1.0}


class UnknownPlantError(ValueError):
    """A plant structure name that is not in :data:`PLANTS`."""


def check_plant(kind: str, what: str = "plant") -> str:
    """``kind`` if it names a plant structure; otherwise :class:`UnknownPlantError`."""
    if kind not in PLANTS:
        raise UnknownPlantError(f"unknown {what} {kind!r}; choose from {', '.join(PLANTS)}")
    return kind


def plant_array(params: Params, kind: str = "paper") -> np.ndarray:
    """Flat float64 description of a plant (layout :data:`PLANT`), as the compiled code reads it.

    Parameters
    ----------
    params : Params
        The physical parameters.
    kind : str, default "paper"
        The equations of motion: ``"paper"`` (eq. (1) of the paper) or ``"rigid"`` (the
        rigid-body model derived from the full Lagrangian).

    Returns
    -------
    numpy.ndarray
        The parameters in :data:`furuta.plant.params.FIELDS` order, then the plant's kind.

    Raises
    ------
    ParameterError
        For an unknown ``kind``.

    Examples
    --------
    >>> import furuta
    >>> p = furuta.plant_array(furuta.Params(), "rigid")
    >>> p.dtype, float(p[0])
    (dtype('float64'), 0.024)
    """
    check_plant(kind)
    return np.concatenate([params.to_array(), [PLANTS[kind]]])


# ---- sine and cosine --------------------------------------------------------------------------
# Cody-Waite split of pi/2: PIO2_1 and PIO2_2 carry 33 significant bits, so ``k * PIO2_1`` and
# ``k * PIO2_2`` are exact for |k| < 2**20 (|x| < 1.6e6 rad); the three parts sum to pi/2 within
# 1e-37 (tests/test_batch.py re-derives them with mpmath).
PIO2_1 = 1.5707963267341256
PIO2_2 = 6.077100506303966e-11
PIO2_3 = 2.0222662487959506e-21
TWO_OVER_PI = 0.6366197723675814
# Taylor coefficients (-1)^n / m!: sine to r^17, cosine to r^18; on |r| <= pi/4 the truncation
# error is below 1e-19
_S = tuple((-1) ** n / math.factorial(2 * n + 1) for n in range(1, 9))
_C = tuple((-1) ** n / math.factorial(2 * n) for n in range(1, 10))
S1, S2, S3, S4, S5, S6, S7, S8 = _S
C1, C2, C3, C4, C5, C6, C7, C8, C9 = _C


@njit(**JIT_LEAF)
def sincos(x):
    """``(sin x, cos x)`` in plain IEEE arithmetic: reduction by ``pi/2``, Taylor polynomials.

    Why not ``np.sin``: a libm call cannot be vectorized, and it was about half the cost of a
    model evaluation.  This function has no calls and no integer conversions, so the batch kernel's
    loop over lanes compiles to SIMD instructions, and its result is the same on every machine
    (libm picks FMA or non-FMA code paths by CPU).  Within 2 ulp of ``np.sin``/``np.cos`` for
    ``|x| < 1.6e6`` (tests/test_batch.py).  It also accepts complex ``x`` near the real axis
    (the quadrant comes from ``x.real`` and the polynomials are analytic), which keeps the
    complex-step linearization exact.
    """
    k = np.rint(x.real * TWO_OVER_PI)
    r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3
    z = r * r
    z2 = z * z
    z4 = z2 * z2
    # Estrin's scheme: short dependency chains (the scalar single-run path is latency-bound)
    s = r + r * z * ((S1 + S2 * z) + z2 * (S3 + S4 * z)
                     + z4 * ((S5 + S6 * z) + z2 * (S7 + S8 * z)))
    c = 1.0 + z * ((C1 + C2 * z) + z2 * (C3 + C4 * z)
                   + z4 * ((C5 + C6 * z) + z2 * (C7 + C8 * z) + z4 * C9))
    q = k - 4.0 * np.floor(0.25 * k)  # quadrant 0..3, kept in floats so that the loop vectorizes
    sn = c if (q == 1.0 or q == 3.0) else s
    cs = s if (q == 1.0 or q == 3.0) else c
    if q >= 2.0:
        sn = -sn
    if q == 1.0 or q == 2.0:
        cs = -cs
    return sn, cs


@njit(**JIT)
def sincos_array(x):
    """:func:`sincos` of every element of the 1-D float64 array ``x``: ``(sin x, cos x)`` as two
    arrays, the compiled code's numbers for a numpy caller (a learned policy's observation,
    :mod:`furuta.control.policy`, is the environments' to the bit)."""
    s = np.empty(x.size)
    c = np.empty(x.size)
    for i in range(x.size):
        s[i], c[i] = sincos(x[i])
    return s, c


@njit(**JIT_LEAF)
def wrap(a):
    """Wrap an angle to [-pi, pi).

    Compiled (numba); also callable from Python with a float or a NumPy array.

    Parameters
    ----------
    a : float or numpy.ndarray
        Angle [rad].

    Returns
    -------
    float or numpy.ndarray
        ``a`` plus the multiple of 2 pi that brings it into [-pi, pi).

    Examples
    --------
    >>> import furuta
    >>> round(furuta.wrap(3.5), 6)
    -2.783185
    >>> furuta.wrap(-3.141592653589793) == -3.141592653589793
    True
    """
    return a - 2.0 * np.pi * np.floor((a + np.pi) / (2.0 * np.pi))


@njit(**JIT_LEAF)
def pendulum_inertia(p):
    """``m22 = Jp + Mp Lp^2/4``: the pendulum's inertia about its pivot (eq. 1, second row of
    the mass matrix); the paper's ``J̄`` is ``2 m22`` (:func:`furuta.control.tecs.J_bar`)."""
    return p[JP] + 0.25 * p[MP] * p[LP] * p[LP]


@njit(**JIT_LEAF)
def mass_matrix_sc(s, c, p):
    """Entries ``(m11, m12, m22)`` of the inertia matrix M(alpha) for ``s, c = sin, cos alpha``."""
    b = 0.25 * p[MP] * p[LP] * p[LP] + p[RIGID] * p[JP]
    m11 = p[JR] + p[JM] + p[MP] * p[LR] * p[LR] + b * s * s
    m12 = 0.5 * p[MP] * p[LP] * p[LR] * c
    return m11, m12, pendulum_inertia(p)


@njit(**JIT)
def mass_matrix(alpha, p):
    """Entries ``(m11, m12, m22)`` of the symmetric inertia matrix M(alpha) (eq. 1 LHS)."""
    return mass_matrix_sc(np.sin(alpha), np.cos(alpha), p)


@njit(**JIT_LEAF)
def bias_forces_sc(s, c, theta_dot, alpha_dot, p):
    """Coriolis/centrifugal terms ``(h1, h2)`` (eq. 1) for ``s, c = sin, cos alpha``."""
    b = 0.25 * p[MP] * p[LP] * p[LP] + p[RIGID] * p[JP]
    h1 = 2.0 * b * s * c * theta_dot * alpha_dot - 0.5 * p[MP] * p[LP] * p[LR] * s * alpha_dot**2
    h2 = -b * s * c * theta_dot * theta_dot
    return h1, h2


@njit(**JIT)
def bias_forces(alpha, theta_dot, alpha_dot, p):
    """Coriolis/centrifugal terms ``(h1, h2)`` of the Euler-Lagrange equations (eq. 1)."""
    return bias_forces_sc(np.sin(alpha), np.cos(alpha), theta_dot, alpha_dot, p)


@njit(**JIT_LEAF)
def potential_forces_sc(theta, s, p):
    """Gradient of the potential ``(dV/dtheta, dV/dalpha)``: cable spring and gravity (eq. 1)."""
    return p[KCABLE] * theta, 0.5 * p[MP] * p[LP] * p[G] * s


@njit(**JIT)
def potential_forces(theta, alpha, p):
    """Gradient of the potential ``(dV/dtheta, dV/dalpha)`` at ``(theta, alpha)``."""
    return potential_forces_sc(theta, np.sin(alpha), p)


@njit(**JIT_LEAF)
def smooth_sign(u):
    """``tanh(u)``, also for complex ``u`` with a large real part (complex-step linearization).

    numba's complex ``tanh`` overflows to nan beyond ``|Re u| ~ 355``; there the equivalent
    ``(1 - e)/(1 + e)`` with ``e = exp(-2|u|)`` is used.  For real ``u`` the result is
    bit-identical to ``np.tanh`` (both are exactly +-1 for ``|u| >= 20``).
    """
    if abs(u.real) < 20.0:
        return np.tanh(u)
    s = 1.0 if u.real > 0.0 else -1.0
    e = np.exp(-2.0 * s * u)
    return s * (1.0 - e) / (1.0 + e)


@njit(**JIT_LEAF)
def friction_forces(theta_dot, alpha_dot, p):
    """Dissipative joint torques ``(f1, f2)`` (viscous plus smooth Coulomb), to be subtracted."""
    f1 = p[DR] * theta_dot
    f2 = p[DP] * alpha_dot
    if p[TAU_CR] != 0.0:
        f1 += p[TAU_CR] * smooth_sign(theta_dot / p[VCOUL])
    if p[TAU_CP] != 0.0:
        f2 += p[TAU_CP] * smooth_sign(alpha_dot / p[VCOUL])
    return f1, f2


@njit(**JIT_LEAF)
def motor_torque(voltage, theta_dot, p):
    """DC motor torque ``tau = kt (V - km theta_dot) / Rm`` (eq. 1, right-hand side)."""
    return p[KT] * (voltage - p[KM] * theta_dot) / p[RM]


@njit(**JIT_LEAF)
def amplifier(v_command, p):
    """Voltage reaching the motor: saturation at ``+-v_max``, then the amplifier dead band."""
    v = min(max(v_command, -p[VMAX]), p[VMAX])
    db = p[DEADBAND]
    if db > 0.0:
        if v > db:
            v -= db
        elif v < -db:
            v += db
        else:
            v = 0.0
    return v


@njit(**JIT_INLINE)
def accelerations(theta, alpha, theta_dot, alpha_dot, voltage, p):
    """Solve ``M q'' = Q - h - dV/dq`` for ``(theta_ddot, alpha_ddot)``; ``voltage`` is applied."""
    s, c = sincos(alpha)
    m11, m12, m22 = mass_matrix_sc(s, c, p)
    h1, h2 = bias_forces_sc(s, c, theta_dot, alpha_dot, p)
    v1, v2 = potential_forces_sc(theta, s, p)
    f1, f2 = friction_forces(theta_dot, alpha_dot, p)
    r1 = motor_torque(voltage, theta_dot, p) - f1 - h1 - v1
    r2 = -f2 - h2 - v2
    det = m11 * m22 - m12 * m12
    return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det


@njit(**JIT_INLINE)
def rk4_step(theta, alpha, theta_dot, alpha_dot, voltage, h, p):
    """One classical RK4 step of length ``h`` with the applied voltage held constant."""
    a1, b1 = accelerations(theta, alpha, theta_dot, alpha_dot, voltage, p)
    hh = 0.5 * h
    t2, al2, td2, ad2 = theta + hh * theta_dot, alpha + hh * alpha_dot, theta_dot + hh * a1, \
        alpha_dot + hh * b1
    a2, b2 = accelerations(t2, al2, td2, ad2, voltage, p)
    t3, al3, td3, ad3 = theta + hh * td2, alpha + hh * ad2, theta_dot + hh * a2, \
        alpha_dot + hh * b2
    a3, b3 = accelerations(t3, al3, td3, ad3, voltage, p)
    t4, al4, td4, ad4 = theta + h * td3, alpha + h * ad3, theta_dot + h * a3, alpha_dot + h * b3
    a4, b4 = accelerations(t4, al4, td4, ad4, voltage, p)
    h6 = h / 6.0
    return (
        theta + h6 * (theta_dot + 2.0 * td2 + 2.0 * td3 + td4),
        alpha + h6 * (alpha_dot + 2.0 * ad2 + 2.0 * ad3 + ad4),
        theta_dot + h6 * (a1 + 2.0 * a2 + 2.0 * a3 + a4),
        alpha_dot + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4),
    )
