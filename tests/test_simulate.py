"""The discrete-time simulator: integrators, result object, exports, metrics, divergence."""

import json
import math
import os

import numpy as np
import pytest

from furuta import (
    LQR,
    QUBE,
    Constant,
    Params,
    Sensors,
    SimulationError,
    Supervisor,
    simulate,
)
from furuta import plant as m
from furuta.control.feedback_linearization import controller_model
from furuta.control.supervisor import MODE_BALANCE, MODE_STOPPED, MODE_SWING
from furuta.sim.metrics import METRIC_KEYS, RUNAWAY_SPEED


def open_loop(volts: float = 0.0, arm_limit: float = 0.0) -> Supervisor:
    return Supervisor(swing=Constant(voltage=volts), balance=None, arm_limit=arm_limit)


def wrapped_error_to_upright(alpha):
    """|alpha - pi| on the circle, computed independently of ``model.wrap``."""
    return np.abs(np.angle(np.exp(1j * (alpha - np.pi))))


# ---- 4. fixed-step RK4 against solve_ivp ------------------------------------------------------
@pytest.mark.parametrize("case", ["closed-loop", "open-loop"])
def test_rk4_against_solve_ivp_converges_at_fourth_order(case):
    """Same sampled controller and hold; only the integrator of each hold interval differs."""
    kw = dict(rate=250.0, t_final=2.0, plant="rigid")
    if case == "closed-loop":  # TECS + LQR swinging up from 0.1 rad (default controller)
        kw.update(x0=(0.0, 0.1, 0.0, 0.0))
    else:  # 1.5 V on a 1 rad swing: the arm spins up, the pendulum swings wildly
        kw.update(x0=(0.0, 1.0, 0.0, 0.0), controller=open_loop(1.5))
    ref = simulate(engine="scipy", **kw)
    errs = []
    for sub in (1, 2, 4):
        r = simulate(substeps=sub, **kw)
        assert r.t.shape == ref.t.shape
        errs.append(np.max(np.abs(r.x[:, :2] - ref.x[:, :2])))
    slopes = np.diff(np.log(errs)) / np.log(0.5)
    assert np.all((slopes > 3.7) & (slopes < 4.5)), (errs, slopes)
    assert errs[-1] < 1e-8
    assert np.ptp(ref.x[:, 1]) > 0.5  # a real motion was compared


# ---- 9. result object ----------------------------------------------------------------------------
def test_result_arrays_and_settings():
    x0 = (0.1, 0.2, -0.3, 0.4)
    r = simulate(controller=open_loop(2.0), x0=x0, t_final=0.5, rate=200.0, plant="rigid")
    n = 100
    assert r.t.shape == (n + 1,) and r.x.shape == (n + 1, 4)
    assert r.voltage.shape == (n + 1,) and r.mode.shape == (n + 1,)
    np.testing.assert_allclose(r.t, np.arange(n + 1) / 200.0, rtol=0, atol=1e-12)
    assert np.array_equal(r.x[0], x0)
    assert np.all(r.voltage == 2.0) and np.all(r.mode == MODE_SWING)
    assert np.array_equal(r.theta, r.x[:, 0]) and np.array_equal(r.alpha, r.x[:, 1])
    assert r.settings["plant"] == "rigid" and r.settings["rate"] == 200.0
    assert r.settings["params"] == Params().as_dict() and r.params == Params()
    assert set(r.metrics) == set(METRIC_KEYS)
    # the recorded accelerations are the model's, consistent with the recorded velocities
    add = r.alpha_ddot()
    assert add[3] == m.accelerations(*r.x[3], 2.0, m.plant_array(Params(), "rigid"))[1]
    fd = np.gradient(r.x[:, 3], r.t)
    assert np.max(np.abs(fd[2:-2] - add[2:-2])) < 0.02 * np.max(np.abs(add))


def test_voltage_is_saturated_at_v_max():
    for v_cmd, v_applied in ((25.0, 6.0), (-25.0, -6.0), (4.0, 4.0)):
        r = simulate(params=Params(v_max=6.0), controller=open_loop(v_cmd), t_final=0.1)
        assert np.all(r.voltage == v_applied)
        assert r.metrics["peak_abs_voltage"] == abs(v_applied)


def test_csv_and_npz_round_trip(tmp_path):
    r = simulate(x0=(0.0, 0.3, 0.0, 0.0), t_final=0.3)
    cols = ["t", "theta", "alpha", "theta_dot", "alpha_dot", "voltage", "mode"]
    expected = np.column_stack([r.t, r.x, r.voltage, r.mode])
    r.save(tmp_path / "run.csv")
    with open(tmp_path / "run.csv") as f:
        assert f.readline().strip().split(",") == cols
    back = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    assert np.array_equal(back, expected)  # repr() floats: exact round trip
    r.save(tmp_path / "run.npz")
    with np.load(tmp_path / "run.npz") as z:
        assert set(cols) <= set(z.files)
        assert np.array_equal(np.column_stack([z[c] for c in cols]), expected)
        assert json.loads(str(z["metrics"])) == r.metrics
        assert json.loads(str(z["settings"]))["x0"] == [0.0, 0.3, 0.0, 0.0]
    assert sorted(os.listdir(tmp_path)) == ["run.csv", "run.npz"]  # no temporary files left
    with pytest.raises(SimulationError, match="csv or .npz"):
        r.save(tmp_path / "run.txt")
    assert list(r.to_pandas().columns) == cols


# ---- metrics semantics ---------------------------------------------------------------------------
def test_metrics_of_a_swing_up_match_the_trajectory():
    r = simulate(x0=(0.0, 0.1, 0.0, 0.0), t_final=9.0)
    met, t, x, v = r.metrics, r.t, r.x, r.voltage
    err = wrapped_error_to_upright(x[:, 1])
    k_catch = int(np.argmax(err < 0.2))
    assert err[k_catch] < 0.2 and np.all(err[:k_catch] >= 0.2)
    assert met["status"] == "ok"
    assert met["caught_at"] == t[k_catch]
    # swings: sign changes of alpha' over the samples before the catch
    sgn = np.sign(x[:k_catch, 3])
    sgn = sgn[sgn != 0]
    assert met["swings"] == int(np.sum(sgn[1:] != sgn[:-1])) and met["swings"] >= 4
    # balanced: every sample of the last second within 0.05 rad of upright
    assert np.all(err[t >= t[-1] - 1.0] < 0.05) and met["balanced"] is True
    assert met["max_abs_theta"] == np.max(np.abs(x[:, 0]))
    assert met["peak_abs_voltage"] == np.max(np.abs(v))
    h = np.diff(t)
    assert met["energy_v2"] == pytest.approx(np.sum(v[:-1] ** 2 * h), rel=1e-12)
    assert met["rms_voltage"] == pytest.approx(math.sqrt(met["energy_v2"] / t[-1]), rel=1e-12)
    assert met["final_state"] == x[-1].tolist() and met["t_end"] == t[-1]
    assert (met["catches"], met["falls"]) == (1, 0)
    assert met["arm_limit_at"] is None and met["diverged_at"] is None
    # the mode switches to balance exactly at the catch and stays there (release = 0)
    assert np.all(r.mode[:k_catch] == MODE_SWING) and np.all(r.mode[k_catch:] == MODE_BALANCE)
    assert {"t": met["caught_at"], "event": "caught"} in r.events()
    assert {"t": met["caught_at"], "event": "mode:balance"} in r.events()


def test_metrics_when_nothing_happens():
    r = simulate(controller=open_loop(0.0), x0=(0.0, 0.0, 0.0, 0.0), t_final=2.0)
    met = r.metrics
    assert met["status"] == "ok" and met["caught_at"] is None and not met["balanced"]
    assert met["swings"] == 0 and met["max_abs_theta"] == 0.0 and met["rms_voltage"] == 0.0
    assert np.all(r.x == 0.0)  # the hanging equilibrium is exact
    # starting upright at rest counts as caught at t = 0 but a fall is not balanced
    r = simulate(controller=open_loop(0.0), x0=(0.0, np.pi - 0.01, 0.0, 0.0), t_final=2.0)
    assert r.metrics["caught_at"] == 0.0 and not r.metrics["balanced"]


def test_arm_limit_stops_the_motor():
    limit = math.radians(135.0)
    r = simulate(controller=open_loop(3.0, arm_limit=limit), x0=(0, 0, 0, 0), t_final=2.0)
    met = r.metrics
    k = int(np.argmax(np.abs(r.x[:, 0]) > limit))
    assert k > 0 and met["status"] == "arm_limit" and met["arm_limit_at"] == r.t[k]
    assert np.all(r.voltage[:k] == 3.0) and np.all(r.voltage[k:] == 0.0)
    assert np.all(r.mode[k:] == MODE_STOPPED)
    assert not met["balanced"]


# ---- divergence ----------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["compiled", "python", "scipy"])
@pytest.mark.parametrize("volts", [1e6, 1e200])
def test_divergence_ends_the_run_without_exception(engine, volts):
    """An absurd amplifier (v_max = volts) spins the arm past the runaway speed (1e6 V) or
    overflows the state to inf/nan (1e200 V) within the first sample."""
    r = simulate(params=Params(v_max=volts), controller=open_loop(volts), t_final=1.0,
                 engine=engine)
    met = r.metrics
    assert met["status"] == "diverged"
    assert met["diverged_at"] == met["t_end"] == pytest.approx(1e-3)
    assert len(r.t) == 2 and np.isnan(r.voltage[-1])
    assert not (np.all(np.isfinite(r.x[-1])) and np.all(np.abs(r.x[-1, 2:]) < RUNAWAY_SPEED))
    assert met["final_state"] == [0.0, 0.1, 0.0, 0.0]  # the last good sample
    json.loads(json.dumps(met), parse_constant=_reject)  # strict JSON: no Infinity / NaN


def _reject(token):
    raise ValueError(f"non-standard JSON constant {token}")


def test_divergence_of_a_motor_beyond_the_runaway_speed():
    """100 V: no-load speed V/km = 2381 rad/s > 1000 rad/s, reached after ~0.6 s."""
    params = Params(v_max=100.0)
    r = simulate(params=params, controller=open_loop(100.0), x0=(0, 0, 0, 0), t_final=3.0)
    met = r.metrics
    assert met["status"] == "diverged"
    assert abs(r.x[-1, 2]) >= RUNAWAY_SPEED > np.max(np.abs(r.x[:-1, 2:]))
    # first-order motor with the hanging pendulum's inertia (Jr + Mp Lr^2 at least):
    tau = (params.Jr + params.Mp * params.Lr**2) * params.Rm / (params.kt * params.km)
    t_quasi = -tau * math.log(1 - RUNAWAY_SPEED * params.km / 100.0)
    assert t_quasi < met["diverged_at"] < 2 * t_quasi  # flung-out pendulum adds inertia
    assert met["diverged_at"] == r.t[-1]


# ---- engines ------------------------------------------------------------------------------------
@pytest.mark.parametrize("sensors", [None, "qube-noisy"])
def test_python_engine_is_bit_identical_to_compiled(sensors):
    kw = dict(x0=(0.0, 0.1, 0.0, 0.0), t_final=8.5, plant="rigid")
    if sensors:
        kw.update(sensors=Sensors(counts=2048, filter=True, wc_theta=50.0, wc_alpha=100.0,
                                  delay=2, noise_theta=1e-3, noise_alpha=1e-3, jitter=0.05),
                  seed=3)
    a = simulate(engine="compiled", **kw)
    b = simulate(engine="python", **kw)
    assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x)
    assert np.array_equal(a.voltage, b.voltage) and np.array_equal(a.mode, b.mode)
    assert a.metrics == b.metrics
    if not sensors:
        assert a.metrics["balanced"]


def test_python_callable_controller():
    # a constant callable is the Constant law, exactly
    a = simulate(controller=open_loop(3.0), x0=(0, 0.5, 0, 0), t_final=1.0)
    b = simulate(controller=lambda t, y: 3.0, x0=(0, 0.5, 0, 0), t_final=1.0, engine="python")
    assert np.array_equal(a.x, b.x) and np.array_equal(a.voltage, b.voltage)
    # an LQR written in plain numpy balances like the packed LQR (to round-off)
    pm = controller_model(m.plant_array(Params(), "paper"))
    lqr = LQR.design(pm)
    K = np.array(lqr.K)
    seen = []

    def balance(t, y):
        seen.append(t)
        e = np.array([y[0], (y[1] - np.pi + np.pi) % (2 * np.pi) - np.pi, y[2], y[3]])
        return -float(K @ e)

    x0 = (0.0, np.pi + 0.1, 0.0, 0.0)
    ref = simulate(controller=Supervisor(swing=None, balance=lqr), x0=x0, t_final=2.0)
    r = simulate(controller=balance, x0=x0, t_final=2.0, engine="python")
    assert np.max(np.abs(r.x - ref.x)) < 1e-10
    assert seen == r.t.tolist()  # called once per sample, at the sample times
    assert r.metrics["balanced"] and abs(r.x[-1, 1] - np.pi) < 1e-3
    # the compiled loop cannot call Python: it hands the run to the stepped loop, same numbers
    c = simulate(controller=balance, x0=x0, t_final=2.0, engine="compiled")
    assert c.settings["engine"] == "python" and np.array_equal(c.x, r.x)


@pytest.mark.parametrize("kwargs, match", [
    (dict(rate=0.0), "rate"), (dict(rate=-5.0), "rate"), (dict(rate=math.nan), "rate"),
    (dict(t_final=0.0), "t_final"), (dict(t_final=-1.0), "t_final"),
    (dict(t_final=math.inf), "t_final"), (dict(substeps=0), "substeps"),
    (dict(substeps=1.5), "substeps"), (dict(x0=(0, 0, 0)), "x0"),
    (dict(x0=(0, math.nan, 0, 0)), "x0"), (dict(engine="euler"), "engine"),
    (dict(rate=1.0, t_final=0.4), "shorter"), (dict(rate=1e9, t_final=1e6), "allow_long=True"),
    (dict(rate=1e9, t_final=1e6, allow_long=True), "memory"),
])
def test_bad_settings_raise_simulation_error(kwargs, match):
    with pytest.raises(SimulationError, match=match):
        simulate(**kwargs)


def test_numpy_scalar_settings_are_accepted():
    a = simulate(rate=np.int64(500), t_final=np.float32(0.5), x0=np.zeros(4))
    b = simulate(rate=500.0, t_final=0.5, x0=(0, 0, 0, 0))
    assert np.array_equal(a.x, b.x)


def test_qube_sensors_still_swing_up():
    """Not bit-identical to the ideal run, but the closed loop works with encoders + filters."""
    r = simulate(sensors=QUBE, t_final=10.0)
    assert r.metrics["caught_at"] is not None and r.metrics["balanced"]
