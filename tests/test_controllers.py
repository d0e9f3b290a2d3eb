"""LQR balance, the supervisor (hand-over, fall-back, safety stop, kick), the tuned energy
baselines, bad gains and the controller flags of the CLI."""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from furuta import control as ctl
from furuta.cli import main
from furuta.control.quanser import quanser_accel, quanser_voltage
from furuta.control.registry import DEFAULT_GAINS, build_controller
from furuta.plant.dynamics import KT, plant_array, wrap
from furuta.plant.linearize import linearize
from furuta.plant.params import get_preset
from furuta.sim.batch import metrics_table, run_batch
from furuta.sim.sensors import IDEAL
from furuta.sim.single import simulate

ARM_LIMIT = math.radians(135.0)
KICK = (1.0, 0.05)  # the same start-up kick for every controller: 1 V for 50 ms


@pytest.fixture(scope="module")
def qs2():
    p = get_preset("qube-servo-2")
    return p, ctl.controller_model(plant_array(p, "paper"))


# ---- LQR ------------------------------------------------------------------------------------
@pytest.mark.parametrize("Q,R", [((5.0, 1.0, 1.0, 1.0), 1.0), ((1.0, 10.0, 0.1, 0.5), 0.3)])
def test_lqr_solves_the_riccati_equation(qs2, Q, R):
    """K = R^-1 B^T P with P the stabilising solution of A^T P + P A - P B R^-1 B^T P + Q = 0
    (checked against scipy's independent CARE solver); the reported eigenvalues are those of
    A - B K and lie in the left half plane."""
    _, pm = qs2
    lqr = ctl.LQR.design(pm, Q=Q, R=R)
    A, B = linearize(pm, [0.0, np.pi, 0.0, 0.0])
    Qm = np.diag(Q)
    P = solve_continuous_are(A, B, Qm, np.array([[R]]))
    res = A.T @ P + P @ A - P @ B @ B.T @ P / R + Qm
    assert np.max(np.abs(res)) < 1e-8 * np.max(np.abs(P))
    np.testing.assert_allclose(lqr.K, (B.T @ P / R).ravel(), rtol=1e-7)
    eig = np.linalg.eigvals(A - B @ np.array(lqr.K)[None, :])
    np.testing.assert_allclose(np.sort_complex(eig), np.sort_complex(np.array(lqr.eigenvalues)),
                               rtol=1e-8)
    assert np.all(eig.real < 0)
    # optimality: the cost of the linear closed loop from x0 is x0^T P x0
    x0 = np.array([0.1, 0.05, -0.2, 0.3])
    Acl = A - B @ np.array(lqr.K)[None, :]
    K = np.array(lqr.K)

    def rhs(_t, z):
        x = z[:4]
        return np.append(Acl @ x, x @ Qm @ x + R * (K @ x) ** 2)

    sol = solve_ivp(rhs, (0.0, 20.0), np.append(x0, 0.0), rtol=1e-11, atol=1e-13)
    assert sol.y[4, -1] == pytest.approx(x0 @ P @ x0, rel=1e-6)


def test_default_lqr_is_close_to_quanser_gains(qs2):
    """Our default design Q = diag(5, 1, 1, 1), R = 1 gives K = [-2.24, 37.67, -1.55, 3.38] on
    [theta, alpha - pi, theta', alpha'] (V = -K x), near the QUBE-Servo 2 courseware gains
    [-2, 35, -1.5, 3]; those also stabilise our linearization.  (``furuta lqr`` designs on the
    preset with its damping; the supervisor designs on the controller's model, without damping,
    which gives [-2.24, 37.63, -1.54, 3.38].)"""
    p, pm = qs2
    lqr = ctl.LQR.design(plant_array(p, "paper"))
    np.testing.assert_allclose(lqr.K, [-2.2361, 37.6712, -1.5541, 3.3806], atol=5e-4)
    np.testing.assert_allclose(build_controller("tecs+lqr", pm).balance.K,
                               [-2.2361, 37.6339, -1.5433, 3.3803], atol=5e-4)
    A, B = linearize(pm, [0.0, np.pi, 0.0, 0.0])
    quanser = np.array([[-2.0, 35.0, -1.5, 3.0]])
    assert np.all(np.linalg.eigvals(A - B @ quanser).real < 0)
    np.testing.assert_allclose(lqr.K, quanser.ravel(), rtol=0.15)


@pytest.mark.parametrize("kind", ["paper", "rigid"])
@pytest.mark.parametrize("x0", [(0.3, np.pi + 0.15, 0.0, 0.0), (-0.2, np.pi - 0.1, 1.0, -1.0),
                                (0.0, -np.pi + 0.1, 0.0, 0.5)])
def test_lqr_holds_the_pendulum_up(qs2, kind, x0):
    p, pm = qs2
    r = simulate(params=p, plant=kind, controller=build_controller("lqr", pm), x0=x0,
                 t_final=6.0)
    assert r.metrics["status"] == "ok" and r.metrics["balanced"]
    assert np.all(r.mode == ctl.MODE_BALANCE)
    assert abs(wrap(r.x[-1, 1] - np.pi)) < 1e-3 and abs(r.x[-1, 0]) < 1e-2


@pytest.mark.parametrize("Q,R", [((5.0, 1.0, 1.0, 1.0), 1.0), ((1.0, 10.0, 0.1, 0.5), 0.3)])
def test_lqr_equals_python_control_bit_for_bit(qs2, Q, R):
    """The design calls SciPy's Riccati solver directly (no python-control import at start-up);
    its gain and closed-loop eigenvalues are exactly those of python-control's ``lqr``."""
    control = pytest.importorskip("control")
    _, pm = qs2
    lqr = ctl.LQR.design(pm, Q=Q, R=R)
    A, B = linearize(pm, [0.0, np.pi, 0.0, 0.0])
    K, _, E = control.lqr(A, B, np.diag(Q), np.array([[R]]), method="scipy")
    assert lqr.K == tuple(float(k) for k in np.asarray(K).ravel())
    assert sorted(lqr.eigenvalues, key=lambda z: (z.real, z.imag)) == sorted(
        (complex(e) for e in np.asarray(E).ravel()), key=lambda z: (z.real, z.imag))


def test_lqr_rejects_an_asymmetric_weight(qs2):
    Q = np.diag([1.0, 1.0, 1.0, 1.0])
    Q[0, 1] = 0.5
    with pytest.raises(ctl.ControllerError, match="symmetric"):
        ctl.LQR.design(qs2[1], Q=Q)


@pytest.mark.parametrize("Q,R,msg", [
    ((1.0, -1.0, 1.0, 1.0), 1.0, "positive semidefinite"),
    ((1.0, 1.0, 1.0, 1.0), 0.0, "R must be > 0"),
    ((1.0, 1.0, 1.0, 1.0), -2.0, "R must be > 0"),
    ((1.0, 1.0, 1.0, 1.0), float("nan"), "R must be > 0"),
    ((1.0, float("inf"), 1.0, 1.0), 1.0, "finite"),
    ((1.0, 1.0, 1.0), 1.0, "4 finite"),
])
def test_lqr_bad_weights(qs2, Q, R, msg):
    with pytest.raises(ctl.ControllerError, match=msg):
        ctl.LQR.design(qs2[1], Q=Q, R=R)


def test_lqr_uncontrollable_plant(qs2):
    pm = qs2[1].copy()
    pm[KT] = 0.0  # no torque: B = 0
    with pytest.raises(ctl.ControllerError, match="not stabilizable"):
        ctl.LQR.design(pm)
    with pytest.raises(ctl.ControllerError, match="4 finite"):
        ctl.Supervisor(swing=None, balance=ctl.LQR(K=(1.0, float("nan"), 0.0, 0.0))).pack(pm)


# ---- supervisor --------------------------------------------------------------------------------
@pytest.mark.parametrize("catch", [0.2, 0.35])
def test_hand_over_at_the_catch_threshold(qs2, catch):
    p, pm = qs2
    r = simulate(params=p, controller=build_controller("tecs+lqr", pm, catch=catch),
                 x0=(0, 0.1, 0, 0), t_final=12.0)
    err = np.abs(wrap(r.x[:, 1] - np.pi))
    k = np.flatnonzero(r.mode == ctl.MODE_BALANCE)[0]
    assert err[k] < catch <= err[k - 1]
    assert np.all(r.mode[:k] == ctl.MODE_SWING) and np.all(r.mode[k:] == ctl.MODE_BALANCE)
    assert r.metrics["caught_at"] == pytest.approx(r.t[k])
    assert len(r.mode) == len(r.t)


def test_fall_back_after_a_knock(qs2):
    """Balanced upright, then knocked (alpha' = 20 rad/s): with release = 0.6 the supervisor
    falls back to the swing-up, which brings the pendulum back (caught again at 1.34 s) and
    balances; without release the LQR keeps trying with saturated voltage and runs the arm into
    the 135 deg stop."""
    p, pm = qs2
    x0 = (0.0, np.pi, 0.0, 20.0)
    r = simulate(params=p, controller=build_controller("tecs+lqr", pm, release=0.6), x0=x0,
                 t_final=12.0)
    m = r.metrics
    assert m["status"] == "ok" and m["balanced"] and m["falls"] == 1 and m["catches"] == 2
    err = np.abs(wrap(r.x[:, 1] - np.pi))
    changes = np.flatnonzero(np.diff(r.mode)) + 1
    assert r.mode[0] == ctl.MODE_BALANCE
    fall, back = changes[0], changes[1]
    assert r.mode[fall] == ctl.MODE_SWING and err[fall] > 0.6 >= err[fall - 1]
    assert r.mode[back] == ctl.MODE_BALANCE and err[back] < 0.2
    assert [e["event"] for e in r.events()][:3] == ["caught", "mode:swing", "mode:balance"]
    r0 = simulate(params=p, controller=build_controller("tecs+lqr", pm), x0=x0, t_final=12.0)
    assert r0.metrics["status"] == "arm_limit" and r0.metrics["falls"] == 0
    assert set(np.unique(r0.mode)) == {ctl.MODE_BALANCE, ctl.MODE_STOPPED}


def test_arm_limit_latches_zero_volts(qs2):
    """The Åström-Furuta law as published (no arm terms, n = 1) drives the arm into the limit:
    from the first sample with |theta| > 135 deg the mode is 'stopped' and 0 V is applied for
    the rest of the run, even when theta comes back; the event is recorded."""
    p, pm = qs2
    sup = ctl.Supervisor(swing=ctl.AstromFuruta(k=20.0, n=1.0, k_p=0.0, k_d=0.0),
                         balance=ctl.LQR.design(pm))
    r = simulate(params=p, controller=sup, x0=(0, 0.1, 0, 0), t_final=5.0)
    m = r.metrics
    over = np.flatnonzero(np.abs(r.x[:, 0]) > ARM_LIMIT)
    k = over[0]
    assert m["status"] == "arm_limit" and m["arm_limit_at"] == pytest.approx(r.t[k])
    assert np.all(r.mode[k:] == ctl.MODE_STOPPED) and np.all(r.mode[:k] != ctl.MODE_STOPPED)
    assert np.all(r.voltage[k:] == 0.0) and np.any(r.voltage[:k] != 0.0)
    assert {"t": r.t[k], "event": "arm_limit"} in r.events()
    # disabled: the same law just keeps going (for analysis)
    r2 = simulate(params=p, controller=ctl.Supervisor(swing=sup.swing, balance=sup.balance,
                                                      arm_limit=0.0), x0=(0, 0.1, 0, 0),
                  t_final=5.0)
    assert r2.metrics["status"] == "ok" and r2.metrics["max_abs_theta"] > ARM_LIMIT
    assert not np.any(r2.mode == ctl.MODE_STOPPED)


def test_kick(qs2):
    p, pm = qs2
    r = simulate(params=p, controller=build_controller("tecs+lqr", pm, kick_voltage=KICK[0],
                                                       kick_time=KICK[1]),
                 x0=(0, 0, 0, 0), t_final=12.0)
    kick = r.t < KICK[1] - 1e-12
    assert kick.sum() == 50
    assert np.all(r.mode[kick] == ctl.MODE_KICK) and np.all(r.voltage[kick] == KICK[0])
    assert r.mode[50] == ctl.MODE_SWING
    assert r.metrics["balanced"]
    # without the kick TECS leaves a pendulum at rest alone: V̄m(0, 0) = 0
    r0 = simulate(params=p, controller=build_controller("tecs+lqr", pm), x0=(0, 0, 0, 0),
                  t_final=1.0)
    assert np.all(r0.voltage == 0.0) and np.all(r0.x == 0.0)


# ---- baselines -------------------------------------------------------------------------------
def test_tuned_baselines_swing_up_and_balance_everywhere(qs2):
    """qube-servo-2, both plants, from alpha(0) = 0.1 and from rest, the same 1 V / 50 ms kick
    for everyone: every default controller is caught and balances with |theta| < 135 deg."""
    p, pm = qs2
    rows, names = [], []
    for name in ("tecs+lqr", "astrom+lqr", "quanser+lqr"):
        c = build_controller(name, pm, kick_voltage=KICK[0], kick_time=KICK[1]).pack(pm)
        for kind in ("paper", "rigid"):
            for a0 in (0.1, 0.0):
                rows.append(([0.0, a0, 0.0, 0.0], plant_array(p, kind), c))
                names.append((name, kind, a0))
    met = metrics_table(run_batch(np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                                  np.array([r[2] for r in rows]), IDEAL.pack(), t_final=15.0))
    limits = {"tecs+lqr": (8.0, 0.8), "astrom+lqr": (4.0, 0.8), "quanser+lqr": (4.0, 1.5)}
    for key, m in zip(names, met, strict=True):
        t_max, th_max = limits[key[0]]
        assert m["status"] == "ok" and m["balanced"], key
        assert m["caught_at"] < t_max and m["max_abs_theta"] < th_max, (key, m)


@pytest.mark.parametrize("swing", [ctl.AstromFuruta(k_p=0.0, k_d=0.0),
                                   ctl.QuanserEnergy(k_p=0.0, k_d=0.0),
                                   ctl.QuanserEnergy(ke=50.0, u_max=6.0, er_factor=1.05,
                                                     k_p=0.0, k_d=0.0)])
def test_energy_laws_without_arm_terms_hit_the_arm_limit(qs2, swing):
    """Without the arm terms the base runs away (the energy laws ignore theta)."""
    p, pm = qs2
    sup = ctl.Supervisor(swing=swing, balance=ctl.LQR.design(pm))
    r = simulate(params=p, controller=sup, x0=(0, 0.1, 0, 0), t_final=15.0)
    assert r.metrics["status"] == "arm_limit" or r.metrics["max_abs_theta"] > ARM_LIMIT


def test_quanser_voltage_is_the_courseware_conversion(qs2):
    _, pm = qs2
    mr = 0.095  # 12 Jr / Lr^2 for Jr = 5.7198e-5, Lr = 0.085
    assert quanser_voltage(1.0, pm) == pytest.approx(8.4 * mr * 0.085 / 0.042, rel=1e-4)
    # energy measure: centroidal Jp in the kinetic term, upright at rest = Mp g Lp
    y = np.array([0.0, 0.3, 0.0, 2.0])
    e = 0.5 * 3.3282e-5 * 4.0 + 0.5 * 0.024 * 9.81 * 0.129 * (1 - np.cos(0.3))
    er = 1.05 * 0.024 * 9.81 * 0.129
    assert quanser_accel(y, 50.0, 6.0, 1.05, pm) == pytest.approx(50.0 * (e - er))


# ---- bad gains -----------------------------------------------------------------------------------
CATCH_MSG = r"catch must be in \(0, 3.14159\)"


@pytest.mark.parametrize("make,msg", [
    (lambda: ctl.TECS(k_theta=-1.0), "k_theta must be >= 0"),
    (lambda: ctl.TECS(kappa=float("nan")), "kappa must be finite"),
    (lambda: ctl.TECS(k_theta=float("inf")), "k_theta must be finite"),
    (lambda: ctl.AstromFuruta(n=0.0), "af_n must be > 0"),
    (lambda: ctl.AstromFuruta(k=-1.0), "af_k must be >= 0"),
    (lambda: ctl.AstromFuruta(k_d=float("nan")), "af_kd must be finite"),
    (lambda: ctl.QuanserEnergy(ke=0.0), "ke must be > 0"),
    (lambda: ctl.QuanserEnergy(u_max=-6.0), "q_umax must be > 0"),
    (lambda: ctl.QuanserEnergy(k_p=-0.5), "q_kp must be >= 0"),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, catch=0.0), CATCH_MSG),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, catch=math.pi),
     CATCH_MSG),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, catch=-0.2), CATCH_MSG),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, catch=0.2, release=0.1),
     "release threshold must exceed"),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, catch=0.2, release=0.2),
     "release threshold must exceed"),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, arm_limit=-1.0), "arm_limit"),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, kick_time=-0.1), "kick_time"),
    (lambda: ctl.Supervisor(swing=ctl.TECS(), balance=None, kick_voltage=float("nan")),
     "kick_voltage must be finite"),
    (lambda: ctl.Supervisor(swing=None, balance=None), "needs a swing-up or a balance"),
])
def test_nonsensical_gains_raise(make, msg):
    with pytest.raises(ctl.ControllerError, match=msg):
        make()


def test_registry_rejects_unknown_names(qs2):
    with pytest.raises(ctl.ControllerError, match="unknown controller 'pid'"):
        build_controller("pid", qs2[1])
    with pytest.raises(ctl.ControllerError, match="unknown controller gain 'kp'"):
        build_controller("tecs", qs2[1], kp=1.0)
    assert set(DEFAULT_GAINS) >= {"kappa", "k_theta", "af_k", "af_n", "af_kp", "af_kd", "q_ke",
                                  "q_umax", "q_er", "q_kp", "q_kd", "catch", "release",
                                  "arm_limit", "kick_voltage", "kick_time", "lqr_r"}


# ---- CLI ------------------------------------------------------------------------------------
def run_cli(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("args,msg", [
    (["--controller", "tecs+lqr", "--k-theta", "-1"], "k_theta must be >= 0"),
    (["--kappa", "nan"], "not a finite number"),
    (["--kappa", "abc"], "not a number"),
    (["--catch", "0"], "catch must be in (0, 3.14159), got 0"),
    (["--catch", "4"], "catch must be in (0, 3.14159), got 4"),
    (["--catch", "0.3", "--release", "0.2"], "release threshold must exceed"),
    (["--kick", "1.0", "-0.1"], "--kick duration must be >= 0"),
    (["--kick", "1.0"], "expected 2 arguments"),
    (["--controller", "astrom+lqr", "--af-n", "0"], "af_n must be > 0"),
    (["--controller", "astrom", "--af-kp", "-1"], "af_kp must be >= 0"),
    (["--controller", "quanser+lqr", "--q-ke", "-5"], "ke must be > 0"),
    (["--controller", "quanser", "--q-kd", "-0.1"], "q_kd must be >= 0"),
    (["--lqr-q", "-1", "1", "1", "1"], "positive semidefinite"),
    (["--lqr-r", "0"], "must be > 0"),
    (["--controller", "pid"], "unknown controller 'pid'"),
    (["--arm-limit", "-5"], "must be > 0"),
])
def test_cli_bad_controller_flags(capsys, tmp_path, args, msg):
    out_file = tmp_path / "run.csv"
    code, out, err = run_cli(capsys, "simulate", *args, "--output", str(out_file))
    assert code == 2
    assert out == ""
    assert err.count("\n") == 1 and err.startswith("furuta") and msg in err
    assert "Traceback" not in err
    assert not out_file.exists()


def test_cli_default_swings_up_and_balances(capsys):
    """``furuta simulate --controller tecs+lqr --alpha0 0.1`` on qube-servo-2 at 10 V."""
    code, out, _ = run_cli(capsys, "simulate", "--controller", "tecs+lqr", "--alpha0", "0.1",
                           "--json")
    m = json.loads(out)
    assert code == 0 and m["status"] == "ok" and m["balanced"]
    assert 5.0 < m["caught_at"] < 8.0 and m["max_abs_theta"] < ARM_LIMIT
    assert m["peak_abs_voltage"] <= 10.0


def test_cli_kappa_is_passed_as_printed(capsys):
    """--kappa is kappa exactly as printed in (25): +1.5 decays, -1.5 swings up."""
    base = ("simulate", "--controller", "tecs", "--preset", "paper-undamped", "--t-final", "10",
            "--json")
    _, out, _ = run_cli(capsys, *base, "--kappa", "1.5", "--k-theta", "49.5")
    assert json.loads(out)["caught_at"] is None
    _, out, _ = run_cli(capsys, *base, "--kappa", "-1.5", "--k-theta", "49.5")
    assert json.loads(out)["caught_at"] < 8.0


def test_cli_flags_reach_the_controller(capsys):
    # --catch: a wider catch region hands over earlier
    _, out, _ = run_cli(capsys, "simulate", "--catch", "0.5", "--json")
    assert json.loads(out)["caught_at"] < 6.0
    # --kick from rest, and baseline gains (the published Åström-Furuta law hits the limit...)
    args = ("simulate", "--controller", "astrom+lqr", "--af-k", "20", "--af-n", "1", "--af-kp",
            "0", "--af-kd", "0", "--t-final", "5", "--json")
    _, out, _ = run_cli(capsys, *args)
    assert json.loads(out)["status"] == "arm_limit"
    # ... and with --no-arm-limit it is not stopped
    _, out, _ = run_cli(capsys, *args, "--no-arm-limit")
    m = json.loads(out)
    assert m["status"] == "ok" and m["max_abs_theta"] > ARM_LIMIT
    _, out, _ = run_cli(capsys, "simulate", "--alpha0", "0", "--kick", "1.0", "0.05", "--json")
    assert json.loads(out)["balanced"]
    _, out, _ = run_cli(capsys, "simulate", "--controller", "quanser+lqr", "--q-kp", "0",
                        "--q-kd", "0", "--json")
    assert json.loads(out)["status"] == "arm_limit"
    # --lqr-q/--lqr-r change the balance gains
    _, out, _ = run_cli(capsys, "lqr", "--lqr-q", "1", "10", "0.1", "0.5", "--lqr-r", "0.3",
                        "--json")
    d = json.loads(out)
    want = ctl.LQR.design(plant_array(get_preset("qube-servo-2")), Q=(1, 10, 0.1, 0.5), R=0.3)
    np.testing.assert_allclose(d["K"], want.K, rtol=1e-12)
    _, out, _ = run_cli(capsys, "simulate", "--controller", "lqr", "--x0", "0", "3.0", "0", "0",
                        "--lqr-q", "1", "10", "0.1", "0.5", "--lqr-r", "0.3", "--t-final", "5",
                        "--json")
    assert json.loads(out)["balanced"]
