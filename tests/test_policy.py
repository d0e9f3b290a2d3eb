"""The learned controller: its file, its observation, its forward pass, its training wrapper."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import furuta
import furuta.envs  # noqa: F401  (registers the environments)
from furuta.control.policy import (
    LAYOUTS,
    SHIPPED,
    SHIPPED_LQR,
    VEL_SCALE,
    History,
    PolicyController,
    PolicyFileError,
    forward,
    load_policy,
    observe,
    save_policy,
)
from furuta.envs.history import HistoryVectorEnv
from furuta.studies.robustness.study import study_sensors


def tiny_layers(n_in: int, seed: int = 0, hidden: int = 5):
    rng = np.random.default_rng(seed)
    return [(rng.normal(size=(hidden, n_in)).astype(np.float32),
             rng.normal(size=hidden).astype(np.float32)),
            (rng.normal(size=(1, hidden)).astype(np.float32),
             rng.normal(size=1).astype(np.float32))]


def write(tmp_path, layout="history-v1", name="p.npz", **kw):
    n_in = LAYOUTS[layout][0]
    opts = dict(layout=layout, rate=100.0, v_max=10.0, sensors=study_sensors(),
                record={"seed": 3})
    if layout == "filtered-v1":
        opts["obs_high"] = [1, 1, 1, 1, 298, 100]
    opts.update(kw)
    path = tmp_path / name
    save_policy(path, tiny_layers(n_in), **opts)
    return path


def test_round_trip_keeps_weights_and_metadata(tmp_path):
    path = write(tmp_path)
    pol = load_policy(path)
    for (w, b), (w0, b0) in zip(pol.layers, tiny_layers(10), strict=True):
        np.testing.assert_array_equal(w, w0)
        np.testing.assert_array_equal(b, b0)
    assert (pol.layout, pol.rate, pol.v_max, pol.record) == ("history-v1", 100.0, 10.0,
                                                             {"seed": 3})
    assert pol.sensors["counts"] == 2048


def test_forward_pass_is_the_closed_form():
    # one hidden ReLU layer of two units, by hand: h = relu([x0 - x1 + 0.5, 2 x1 - 1]),
    # a = tanh(0.3 h0 - 0.7 h1 + 0.1)
    layers = [(np.array([[1.0, -1.0], [0.0, 2.0]], dtype=np.float32),
               np.array([0.5, -1.0], dtype=np.float32)),
              (np.array([[0.3, -0.7]], dtype=np.float32), np.array([0.1], dtype=np.float32))]
    for x0, x1 in [(0.2, 0.9), (-1.0, 0.1), (2.0, 3.0), (0.0, 0.0)]:
        h0, h1 = max(x0 - x1 + 0.5, 0.0), max(2 * x1 - 1, 0.0)
        w = [float(np.float32(v)) for v in (0.3, 0.7, 0.1)]  # the weights as stored
        want = math.tanh(w[0] * h0 - w[1] * h1 + w[2])
        assert forward(layers, np.array([x0, x1]))[0] == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize("change, words", [
    ({"layout": "history-v9"}, "observation layout 'history-v9'"),
    ({"version": 99}, "format version 99"),
    ({"format": "other"}, "not a furuta-policy file"),
])
def test_a_file_of_another_layout_or_version_is_refused(tmp_path, change, words):
    path = write(tmp_path)
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    meta = json.loads(str(data["meta"]))
    meta.update(change)
    data["meta"] = np.array(json.dumps(meta))
    np.savez(path, **data)
    with pytest.raises(PolicyFileError, match=words) as err:
        load_policy(path)
    assert "\n" not in str(err.value)
    assert isinstance(err.value, ValueError)


def test_a_missing_or_foreign_file_is_one_line(tmp_path):
    with pytest.raises(PolicyFileError, match="no such file"):
        load_policy(tmp_path / "none.npz")
    (tmp_path / "x.npz").write_text("hello")
    with pytest.raises(PolicyFileError, match="not a policy file"):
        load_policy(tmp_path / "x.npz")
    np.savez(tmp_path / "y.npz", W0=np.zeros((2, 10)))
    with pytest.raises(PolicyFileError, match="no metadata"):
        load_policy(tmp_path / "y.npz")


def test_layers_that_do_not_fit_the_layout_are_refused(tmp_path):
    with pytest.raises(PolicyFileError, match="expected 10 inputs"):
        save_policy(tmp_path / "p.npz", tiny_layers(6), layout="history-v1", rate=100.0,
                    v_max=10.0, sensors=study_sensors())
    assert not (tmp_path / "p.npz").exists()


def test_check_run_names_a_rate_or_sensor_mismatch(tmp_path):
    ctrl = PolicyController(write(tmp_path))
    sensors = study_sensors()
    assert ctrl.check_run(500.0, sensors) is None
    assert ctrl.check_run(1000.0, sensors) is None
    assert "250 Hz is not a whole multiple" in ctrl.check_run(250.0, sensors)
    assert "not a whole multiple" in ctrl.check_run(50.0, sensors)
    msg = ctrl.check_run(500.0, sensors.__class__(**{**vars(sensors), "counts": 4096}))
    assert "counts=2048" in msg and "counts=4096" in msg
    # the history layout reads no filtered velocity: the filter's cutoff does not matter ...
    assert ctrl.check_run(500.0, sensors.__class__(**{**vars(sensors), "wc_alpha": 80.0})) \
        is None
    # ... but it does for the environments' own observation
    filt = PolicyController(write(tmp_path, "filtered-v1", "f.npz"))
    assert "wc_alpha=50.0" in filt.check_run(500.0, sensors.__class__(
        **{**vars(sensors), "wc_alpha": 80.0}))


def test_history_observation_by_hand(tmp_path):
    ctrl = PolicyController(write(tmp_path))
    y0 = np.array([0.1, 3.1, 5.0, -2.0])
    obs = ctrl.observation(y0)
    np.testing.assert_allclose(obs[4:], 0.0)  # one frame: no velocity, no past action
    ctrl.history.act(0.25)
    y1 = np.array([0.12, -3.1, 0.0, 0.0])     # alpha crossed pi: the difference is wrapped
    obs = ctrl.observation(y1)
    d_al = (2 * math.pi - 6.2) * 100.0
    np.testing.assert_allclose(obs, np.float32([
        math.cos(0.12), math.sin(0.12), math.cos(-3.1), math.sin(-3.1),
        0.02 * 100 / VEL_SCALE, d_al / VEL_SCALE, 0, 0, 0.25, 0]), rtol=1e-5, atol=1e-5)
    ctrl.reset()
    np.testing.assert_allclose(ctrl.observation(y1)[4:], 0.0)


def test_observation_agrees_with_the_environment_where_they_overlap():
    env = gym.make("furuta/SwingUp-v0", fidelity="realistic")
    obs, _ = env.reset(seed=4)
    high = env.unwrapped.config.observation_high()
    rng = np.random.default_rng(0)
    h = History("history-v1")
    h.start(env.unwrapped.measurement)
    for _ in range(60):
        y = env.unwrapped.measurement
        filt = observe("filtered-v1", y[None, :2], np.zeros(0), 100.0, y, high)
        np.testing.assert_array_equal(filt, obs)
        hist = observe("history-v1", h.angles, h.actions, 100.0)
        np.testing.assert_array_equal(hist[:4], obs[:4])
        obs, *_ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        h.push(env.unwrapped.measurement)


def env_options(**kw):
    return {"fidelity": "realistic", "reward": "exp-quadratic", "t_final": 0.5, **kw}


@pytest.mark.parametrize("balance", ["none", "lqr"])
def test_the_wrapper_sees_what_the_controller_sees(tmp_path, balance):
    K = furuta.build_controller("lqr", furuta.Params()).balance.K
    env = HistoryVectorEnv([(1, env_options(rate=500.0)), (1, env_options(rate=1000.0))],
                           balance=balance, lqr_gain=K,
                           )
    ctrls = [PolicyController(write(tmp_path)) for _ in range(2)]
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(120):  # 1.2 s: two resets of each lane (0.5 s episodes)
        for i, c in enumerate(ctrls):
            np.testing.assert_array_equal(c.observation(env.measurements[i]), obs[i])
        a = rng.uniform(-1, 1, (2, 1))
        for i, c in enumerate(ctrls):
            c.history.act(a[i, 0])
        obs, r, te, tr, info = env.step(a)
        assert np.all((r >= 0) & (r <= 1))
        for i in np.flatnonzero(te | tr):
            ends += 1
            assert info["metrics"][i] is not None
            ctrls[i].reset()
    assert ends == 4


def test_the_wrapper_holds_the_action_for_the_loop_samples():
    env = HistoryVectorEnv([(1, env_options(rate=500.0, t_final=1.0))])
    env.reset(seed=0)
    base = env.groups[0].base
    env.step(np.array([[0.5]]))
    assert env.groups[0].hold == 5
    assert base._lanes.io[furuta.envs.kernel.IO_K, 0] == 5
    assert base._lanes.io[furuta.envs.kernel.IO_V, 0] == pytest.approx(5.0)


def test_the_wrapper_refuses_a_rate_that_does_not_divide():
    with pytest.raises(ValueError, match="not a whole multiple"):
        HistoryVectorEnv([(1, env_options(rate=250.0))], rate=100.0)


@pytest.mark.parametrize("path, balance", [(None, "none"), (SHIPPED_LQR, "lqr")])
def test_the_shipped_policies_load_and_give_finite_volts(path, balance):
    ctrl = PolicyController(path)
    assert ctrl.path.is_file() and ctrl.path.parent == SHIPPED.parent
    assert ctrl.path.stat().st_size < 300_000
    assert ctrl.balance == balance
    assert ctrl.check_run(500.0, study_sensors()) is None
    rng = np.random.default_rng(0)
    ctrl.reset()
    for k in range(50):
        y = np.array([rng.uniform(-1, 1), rng.uniform(-4, 4), rng.uniform(-20, 20),
                      rng.uniform(-30, 30)])
        v = ctrl.step(k / ctrl.rate, y)
        assert math.isfinite(v) and abs(v) <= ctrl.v_max
    rec = ctrl.policy.record
    for key in ("command", "algorithm", "seed", "reward", "randomize", "env_steps",
                "train_wall_s", "study"):
        assert key in rec
    assert rec["study"]["plants"]["paper"]["success_rate"] >= 0.95


def test_numpy_forward_pass_equals_the_torch_actor(tmp_path):
    pytest.importorskip("torch")
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import SAC  # noqa: PLC0415  (optional: skipped without it)

    from furuta.envs.sb3_policy import HistorySB3VecEnv, actor_layers  # noqa: PLC0415  (idem)

    env = HistorySB3VecEnv(HistoryVectorEnv([(2, env_options(rate=500.0))]), seed=0)
    model = SAC("MlpPolicy", env, policy_kwargs={"net_arch": [16, 16]}, seed=0, device="cpu",
                learning_starts=10, buffer_size=200)
    model.learn(40)
    path = tmp_path / "sac.npz"
    save_policy(path, actor_layers(model), layout="history-v1", rate=100.0, v_max=10.0,
                sensors=study_sensors())
    ctrl = PolicyController(path)
    space = env.observation_space
    obs = np.random.default_rng(0).uniform(space.low, space.high, (64, 10)).astype(np.float32)
    want = model.predict(obs, deterministic=True)[0][:, 0]
    got = np.array([ctrl.action(o) for o in obs])
    np.testing.assert_allclose(got, want, atol=1e-5)
