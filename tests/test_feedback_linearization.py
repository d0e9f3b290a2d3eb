"""The linearizing feedback (2) and the closed loop (3), and where the input loses authority.

``controllers.fl_voltage`` computes eq. (2) from the model's mass matrix and bias terms.  Here
it is checked against eq. (2) typed in by hand from the paper, and the closed loop it produces
on the plant is checked against eq. (3).
"""

import json

import numpy as np
import pytest

from furuta import control as ctl
from furuta.control import tecs
from furuta.control.astrom import astrom_accel
from furuta.control.energy import sign_nonzero
from furuta.control.quanser import quanser_accel
from furuta.plant.dynamics import DP, DR, TAU_CP, TAU_CR, accelerations, mass_matrix, plant_array
from furuta.plant.energy import pendulum_energy
from furuta.plant.params import get_preset

RNG = np.random.default_rng(20180)


def _undamped(kind="paper"):
    p = get_preset("paper-undamped")
    return p, plant_array(p, kind)


def _random_states(n=200, speed=8.0):
    x = np.empty((n, 4))
    x[:, 0] = RNG.uniform(-2.0, 2.0, n)
    x[:, 1] = RNG.uniform(-np.pi, np.pi, n)
    x[:, 2:] = RNG.uniform(-speed, speed, (n, 2))
    return x


def eq2_as_printed(y, vbar, p, *, alpha_squared=False):
    """Eq. (2) typed from the paper.  The printed ``sin(a) a^2`` is used only when
    ``alpha_squared``; otherwise it is read as ``sin(a) a'^2`` (erratum 2)."""
    Mp, Lp, Lr, Jp, Jr, Rm, kt, km, g = p.Mp, p.Lp, p.Lr, p.Jp, p.Jr, p.Rm, p.kt, p.km, p.g
    th, al, thd, ald = y
    c, s = np.cos(al), np.sin(al)
    d = 4.0 * Jp + Mp * Lp**2
    last = al**2 if alpha_squared else ald**2
    return (Mp**2 * Lp**2 * Lr * Rm / (2.0 * kt * d) * c * s * (Lp * c * thd**2 - 2.0 * g)
            + Mp * Lp**2 * Rm / (2.0 * kt) * c * s * ald * thd
            + Rm / kt * (Mp * Lr**2 + 0.25 * Mp * Lp**2 * (1.0 - c**2) + Jr
                         - Mp**2 * Lp**2 * Lr**2 / d * c**2)
            * (Lp / (2.0 * Lr) * s * thd**2 + vbar)
            - Mp * Lp * Lr * Rm / (2.0 * kt) * s * last
            + km * thd)


def test_fl_voltage_equals_eq2_with_alpha_dot_squared():
    p, pa = _undamped()
    x = _random_states()
    vbar = RNG.uniform(-50.0, 50.0, len(x))
    ours = np.array([ctl.fl_voltage(xi, vi, pa) for xi, vi in zip(x, vbar, strict=True)])
    typed = np.array([eq2_as_printed(xi, vi, p) for xi, vi in zip(x, vbar, strict=True)])
    np.testing.assert_allclose(ours, typed, rtol=1e-12, atol=1e-12 * np.max(np.abs(typed)))
    # the literal alpha^2 of the print is a different law: off by volts at typical states
    printed = np.array([eq2_as_printed(xi, vi, p, alpha_squared=True)
                        for xi, vi in zip(x, vbar, strict=True)])
    assert np.max(np.abs(printed - ours)) > 0.1
    # ... and exactly by the term Mp Lp Lr Rm/(2 kt) sin(a) (a'^2 - a^2)
    k = p.Mp * p.Lp * p.Lr * p.Rm / (2.0 * p.kt)
    np.testing.assert_allclose(printed - ours, k * np.sin(x[:, 1]) * (x[:, 3]**2 - x[:, 1]**2),
                               rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize("compensate", [False, True])
def test_closed_loop_is_eq3_exactly(compensate):
    """On the plant (no saturation), V = fl_voltage gives eq. (3) to round-off.  With damping
    compensated, the arm equation stays exact and the pendulum equation gains its own,
    uncancellable, damping term ``2 Dp alpha'`` (J̄ = 2 m22)."""
    if compensate:  # damped plant, controller model that knows the damping
        p = get_preset("qube-servo-2")
        pa = plant_array(p, "paper")
    else:  # undamped plant, the paper's controller
        p, pa = _undamped()
    pm = ctl.controller_model(pa, compensate_damping=compensate)
    Jbar = tecs.J_bar(pm)
    x = _random_states()
    for xi in x:
        vbar = RNG.uniform(-100.0, 100.0)
        v = ctl.fl_voltage(xi, vbar, pm)
        thdd, aldd = accelerations(xi[0], xi[1], xi[2], xi[3], v, pa)
        s, c = np.sin(xi[1]), np.cos(xi[1])
        arm = thdd - p.Lp / (2.0 * p.Lr) * s * xi[2] ** 2
        pend_lhs = Jbar * aldd + p.Mp * p.Lp * p.g * s + 2.0 * p.Dp * xi[3]
        pend_rhs = -p.Mp * p.Lp * p.Lr * c * vbar
        scale = 1.0 + abs(vbar) + xi[2] ** 2
        assert abs(arm - vbar) < 1e-10 * scale
        assert abs(pend_lhs - pend_rhs) < 1e-10 * p.Mp * p.Lp * p.g * scale


def test_accel_form_on_the_rigid_plant():
    """fl_voltage_for_accel gives the requested arm acceleration on whatever model it is given
    (here the rigid-body plant with its own model)."""
    _, pa = _undamped("rigid")
    for xi in _random_states(50):
        want = RNG.uniform(-200.0, 200.0)
        v = ctl.fl_voltage_for_accel(xi, want, pa)
        assert accelerations(xi[0], xi[1], xi[2], xi[3], v, pa)[0] == pytest.approx(want, abs=1e-9)


@pytest.mark.parametrize("kind", ["paper", "rigid"])
def test_mass_matrix_is_positive_definite_for_all_alpha(kind):
    """det M > 0 for every alpha, so the linearizing feedback never divides by zero.  Its
    minimum, at cos^2 a = 1, is (Jr + Jm) m22 + Mp Lr^2 Jp."""
    p, pa = _undamped(kind)
    a = np.linspace(-np.pi, np.pi, 20001)
    m11, m12, m22 = mass_matrix(a, pa)
    det = m11 * m22 - m12**2
    m22_ = p.Jp + 0.25 * p.Mp * p.Lp**2
    assert np.all(m11 > 0) and np.all(det > 0)
    assert det.min() == pytest.approx((p.Jr + p.Jm) * m22_ + p.Mp * p.Lr**2 * p.Jp, rel=1e-9)


@pytest.mark.parametrize("kind", ["paper", "rigid"])
@pytest.mark.parametrize("alpha", [np.pi / 2, -np.pi / 2])
def test_no_authority_over_the_pendulum_at_horizontal(kind, alpha):
    """At alpha = +-pi/2 the coupling m12 ~ cos(alpha) vanishes: the voltage changes theta''
    but neither alpha'' nor the pendulum energy.  The feedback itself stays finite there."""
    _, pa = _undamped(kind)
    th, thd, ald = 0.3, 2.0, -1.5
    a1 = accelerations(th, alpha, thd, ald, -10.0, pa)
    a2 = accelerations(th, alpha, thd, ald, 10.0, pa)
    assert abs(a2[0] - a1[0]) > 100.0  # the arm responds strongly
    assert a2[1] == pytest.approx(a1[1], abs=1e-12)  # the pendulum does not
    # pendulum energy rate alpha' (m22 alpha'' + dV/dalpha) is the same for any voltage
    m22 = mass_matrix(alpha, pa)[2]
    rates = [ald * (m22 * a[1] + 0.5 * pa[0] * pa[1] * pa[8] * np.sin(alpha)) for a in (a1, a2)]
    assert rates[0] == pytest.approx(rates[1], abs=1e-12)
    # the feedback is smooth through alpha = pi/2 (no division by cos alpha)
    pm = ctl.controller_model(pa)
    da = np.linspace(-1e-3, 1e-3, 21)
    v = np.array([ctl.fl_voltage(np.array([th, alpha + d, thd, ald]), 5.0, pm) for d in da])
    assert np.all(np.isfinite(v)) and np.max(np.abs(np.diff(v))) < 1e-2


def test_energy_rate_18_vanishes_at_horizontal():
    """Along (3) the total energy rate is H_e = -(Mp Lp Lr / J̄) cos(a) V̄m (eq. 18): zero at
    alpha = +-pi/2 whatever V̄m, and the TECS shape (22) is zero there too, leaving only the
    arm-rate term of (25)."""
    _, pa = _undamped()
    pm = ctl.controller_model(pa)
    for alpha in (np.pi / 2, -np.pi / 2):
        y = np.array([0.1, alpha, 1.3, 0.7])
        for vbar in (-30.0, 0.0, 30.0):
            aldd = accelerations(*y, ctl.fl_voltage(y, vbar, pm), pa)[1]
            assert tecs.total_energy_rate(alpha, aldd, pm) == pytest.approx(0.0, abs=1e-12)
        assert tecs.swing_shape(alpha) == pytest.approx(0.0, abs=1e-15)
        assert tecs.tecs_vbar(alpha, 1.3, -1.5, 49.5, pm) == pytest.approx(-49.5 * 1.3, rel=1e-12)


def test_energy_laws_at_horizontal():
    """The Åström-Furuta and Quanser laws still command an arm acceleration at alpha = +-pi/2
    (sign(0) is taken as +1, and cos(pi/2) is 6e-17 in floating point), which moves the arm but
    cannot change the pendulum energy there (previous test)."""
    _, pa = _undamped()
    pm = ctl.controller_model(pa)
    y = np.array([0.0, np.pi / 2, 0.0, 0.0])
    e = (pendulum_energy(y[1], y[3], pm) - pa[0] * pa[8] * pa[1]) / (0.5 * pa[0] * pa[8] * pa[1])
    assert e == pytest.approx(-1.0)
    u = astrom_accel(y, 50.0, 0.2, pm)
    assert u == pytest.approx(-0.2 * 9.81)  # saturated, sign(0 * cos) -> +1
    assert sign_nonzero(0.0) == 1.0 and sign_nonzero(-0.0) == 1.0
    assert quanser_accel(y, 50.0, 6.0, 1.05, pm) < 0.0


def test_the_linearization_never_cancels_dry_friction():
    """``compensate_damping`` cancels the model's viscous damping only: the dry-friction levels
    are dropped from the controller's model either way, the viscous ones kept when asked."""
    p = get_preset("qube-servo-3-identified")
    assert p.tau_cr > 0 and p.tau_cp > 0 and p.Dr > 0 and p.Dp > 0
    pa = plant_array(p, "paper")
    plain, comp = ctl.controller_model(pa), ctl.controller_model(pa, compensate_damping=True)
    for pm in (plain, comp):
        assert pm[TAU_CR] == 0.0 and pm[TAU_CP] == 0.0
    assert plain[DR] == 0.0 and plain[DP] == 0.0
    assert comp[DR] == p.Dr and comp[DP] == p.Dp
    # everything else is the plant's
    keep = np.ones(len(pa), dtype=bool)
    keep[[TAU_CR, TAU_CP, DR, DP]] = False
    assert np.array_equal(comp[keep], pa[keep]) and np.array_equal(plain[keep], pa[keep])


def test_the_robust_tecs_swings_up_a_preset_with_dry_friction(capsys):
    """The robust TECS (docs/robustness.md) designed on and run against the identified QS3,
    whose model has dry friction: caught and balanced.  When its linearization also cancelled
    the dry friction it hit the arm limit here (docs/uncertainty.md)."""
    from furuta.cli import main

    assert main(["simulate", "--gains", "tecs-robust", "--preset", "qube-servo-3-identified",
                 "--fidelity", "realistic", "--t-final", "8", "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["status"] == "ok" and m["caught_at"] is not None and m["balanced"]
