"""traj+lqr (furuta.studies.optimal.tracking, docs/tracking.md): the time-varying LQR about a
near-time-optimal plan, its handover to the balance LQR, its cache and its errors.

Every design here uses a coarse plan (meshes of 20 and 40 intervals) in a cache folder of its
own, so the tests neither read nor fill the user's cache."""

from __future__ import annotations

import numpy as np
import pytest

from furuta import simulate
from furuta.plant.params import get_preset
from furuta.sim.sensors import QUBE
from furuta.studies.optimal import OptimalError
from furuta.studies.optimal.tracking import design_tracking, traj_lqr
from furuta.studies.optimal.tracking.design import _folder, version

MESH = (20, 40)
MODEL = get_preset("qube-servo-2")
REST = (0.0, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module", autouse=True)
def own_cache(tmp_path_factory):
    mp = pytest.MonkeyPatch()
    folder = tmp_path_factory.mktemp("furuta-cache")
    mp.setenv("FURUTA_OPTIMAL_CACHE", str(folder))
    yield folder
    mp.undo()


@pytest.fixture(scope="module")
def ctrl():
    return traj_lqr(MODEL, mesh=MESH)


def run(c, params=MODEL, x0=REST, t_final=2.0, **kw):
    return simulate(params=params, controller=c, engine="python", x0=x0, t_final=t_final, **kw)


def plan_error(c, r) -> np.ndarray:
    """max |x - x_ref| over the plan, per state component (true state, not the estimate)."""
    n = c.design.n
    return np.abs(r.x[:n] - c.sign * c.design.x_ref[:n]).max(axis=0)


def test_nominal_plant_swings_up_and_is_caught(ctrl):
    r = run(ctrl)
    m = r.metrics
    assert [p for _, p in ctrl.events] == ["balance"]  # no fallback
    assert ctrl.events[0][0] == pytest.approx(ctrl.design.n / 1000.0)
    # caught within 15 % of the 8.5 V plan, and held upright to the end
    assert m["caught_at"] < 1.15 * ctrl.design.t_plan
    assert m["balanced"] and m["status"] == "ok"
    assert m["peak_abs_voltage"] <= 10.0 + 1e-12
    # the balance LQR brings the arm back from the plan's end angle (~1.2 rad) towards 0
    assert abs(r.x[-1, 0]) < 0.5 * abs(ctrl.design.x_ref[-1, 0])


def test_exact_model_follows_the_plan_closely(ctrl):
    r = run(ctrl, t_final=0.5)
    e = plan_error(ctrl, r)
    # the reference is a coarse collocation polynomial, not an exact solution of the plant,
    # and the voltage is held per sample: the feedback keeps the plant within 0.5 mrad of it
    # (measured: 8e-5 rad, 2e-3 rad/s)
    assert np.all(e[:2] < 5e-4) and np.all(e[2:] < 1e-2)
    n = ctrl.design.n
    # the feedback only corrects: the voltage stays within 50 mV of the plan's (measured 8 mV)
    assert np.abs(r.voltage[:n] - ctrl.design.u_ref[:n]).max() < 0.05


def test_tracking_error_shrinks_with_the_model_error(ctrl):
    errs = []
    for s in (0.2, 0.1, 0.0):  # the plant's arm inertia 20 %, 10 %, 0 % above the model's
        r = run(ctrl, params=MODEL.with_(Jr=MODEL.Jr * (1 + s)), t_final=0.5)
        assert "fallback" not in [p for _, p in ctrl.events]
        errs.append(plan_error(ctrl, r))
    errs = np.array(errs)
    assert np.all(np.diff(errs, axis=0) < 0), errs
    # in proportion to the model error (a linear feedback about the plan; measured 2.0)
    assert np.all((1.7 < errs[0] / errs[1]) & (errs[0] / errs[1] < 2.4))
    assert np.all(errs[2, :2] < 5e-4)


def test_realistic_sensors_are_tracked_through_the_observer():
    c = traj_lqr(MODEL, sensors=QUBE, mesh=MESH)
    assert c.design.L.shape[2] == 2  # the angles only: the filtered speeds lag by 20 ms
    for a0 in (0.2, -0.2):
        r = run(c, x0=(0.0, a0, 0.0, 0.0), sensors=QUBE, seed=3)
        assert [p for _, p in c.events] == ["balance"]
        assert r.metrics["balanced"]
        assert r.metrics["caught_at"] < 1.15 * c.design.t_plan


def test_start_angle_picks_the_mirror_image(ctrl):
    """The equations are odd in (x, V): from alpha0 and -alpha0 the runs mirror each other."""
    a = run(ctrl, x0=(0.0, 0.15, 0.0, 0.0), t_final=0.4)
    sa = ctrl.sign
    b = run(ctrl, x0=(0.0, -0.15, 0.0, 0.0), t_final=0.4)
    assert ctrl.sign == -sa
    np.testing.assert_allclose(a.x, -b.x, atol=1e-9)
    np.testing.assert_allclose(a.voltage, -b.voltage, atol=1e-9)


def test_a_plant_too_far_from_the_model_falls_back_to_the_energy_swing_up(ctrl):
    # a motor 17 % weaker than the model's: the plan's 15 % margin is not enough
    r = run(ctrl, params=MODEL.with_(Rm=MODEL.Rm * 1.2), t_final=3.0)
    assert [p for _, p in ctrl.events] == ["fallback"]
    n = ctrl.design.n
    assert np.abs(np.angle(np.exp(1j * (r.x[n, 1] - np.pi)))) > ctrl.catch  # missed the catch
    assert r.metrics["balanced"]  # the energy-targeted TECS and its LQR balance it after all


def test_the_design_is_cached(own_cache):
    kw = dict(mesh=MESH, rate=500.0)  # the fixture's plan, another rate: a new design
    first = design_tracking(MODEL, **kw)
    second = design_tracking(MODEL, **kw)
    assert not first.cached and second.cached
    for name in ("t", "x_ref", "u_ref", "K", "A", "B", "L"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
    assert len(list((own_cache / f"tracking-{version()}").glob("*.npz"))) >= 1
    assert not design_tracking(MODEL, **kw, Q=(5.0, 40.0, 0.5, 0.5)).cached  # another key
    # the plan at 85 % of 10 V is slower than the 10 V bound (0.2545 s) and stays within 8.5 V
    assert first.t_plan > 0.2545
    assert np.abs(first.u_ref).max() <= 8.5 + 1e-9
    assert first.n == int(np.ceil(first.t_plan * 500.0 - 1e-9))


@pytest.mark.parametrize("kw, match", [
    ({"margin": 1.2}, "margin"),
    ({"margin": 0.0}, "margin"),
    ({"rate": 0.0}, "rate"),
    ({"Q": (1.0, -1.0, 1.0, 1.0)}, "Q must be"),
    ({"R": 0.0}, "R must be"),
    ({"w": -1.0}, "process noise"),
    ({"v_max": float("nan")}, "v_max"),
    ({"mirror": "left"}, "mirror"),
    ({"catch": 0.5, "release": 0.4}, "release"),
    ({"abort": 4.0}, "abort"),
    ({"fallback": "lqr"}, "fallback"),
])
def test_bad_options_are_clear_errors(kw, match):
    with pytest.raises(OptimalError, match=match):
        traj_lqr(MODEL, mesh=MESH, **kw)


def test_a_wrong_rate_is_an_error(ctrl):
    with pytest.raises(ValueError, match="designed for 1000 Hz"):
        run(ctrl, rate=500.0, t_final=0.1)


def test_the_cache_folder_follows_xdg(monkeypatch, tmp_path):
    monkeypatch.delenv("FURUTA_OPTIMAL_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert _folder() == tmp_path / "furuta" / f"tracking-{version()}"
    monkeypatch.setenv("FURUTA_OPTIMAL_CACHE", "off")
    assert _folder() is None
