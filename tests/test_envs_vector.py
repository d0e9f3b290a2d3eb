"""The vector environment: ``gymnasium.make_vec`` gives the compiled lanes, each lane is the single
environment with the same seed bit for bit (through autoresets, with randomized plants, on one
thread or several), and the three autoreset modes behave as Gymnasium documents them."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import furuta.envs  # noqa: F401  (registers the environments)
from furuta.envs import BalanceVectorEnv, EnvOptionError, SwingUpVectorEnv
from furuta.envs.lanes import PARALLEL_FROM
from furuta.sim.threads import num_threads


def single_runs(env_id, seeds, acts, **kw):
    """Each seed's single environment fed ``acts[:, i]``, reset as NEXT_STEP autoreset does:
    the step after an episode's end is a reset (its action unused, reward 0)."""
    out = []
    for i, seed in enumerate(seeds):
        env = gym.make(env_id, **kw).unwrapped
        obs, _ = env.reset(seed=seed)
        rows = [(obs, 0.0, False, False)]
        done = False
        for a in acts[:, i]:
            if done:
                obs, _ = env.reset()
                rows.append((obs, 0.0, False, False))
                done = False
                continue
            obs, r, te, tr, _ = env.step(a)
            rows.append((obs, r, te, tr))
            done = te or tr
        out.append(rows)
    return out


def vector_run(env_id, n, seed, acts, **kw):
    envs = gym.make_vec(env_id, num_envs=n, **kw)
    obs, _ = envs.reset(seed=seed)
    rows = [(obs, np.zeros(n), np.zeros(n, bool), np.zeros(n, bool))]
    for a in acts:
        obs, r, te, tr, _ = envs.step(a)
        rows.append((obs, r, te, tr))
    return rows


def assert_lanes_match(vec_rows, singles, lanes):
    for i, lane in zip(lanes, singles, strict=True):
        for k, (v, s) in enumerate(zip(vec_rows, lane, strict=True)):
            assert np.array_equal(v[0][i], s[0]), (i, k)
            assert v[1][i] == s[1] and v[2][i] == s[2] and v[3][i] == s[3], (i, k)


def test_make_vec_uses_the_compiled_lanes():
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=8)
    assert isinstance(envs.unwrapped, SwingUpVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.observation_space.shape == (8, 6) and envs.action_space.shape == (8, 1)
    assert envs.single_observation_space == gym.make("furuta/SwingUp-v0").observation_space
    assert isinstance(gym.make_vec("furuta/Balance-v0", num_envs=2).unwrapped,
                      BalanceVectorEnv)
    obs, info = envs.reset(seed=0)
    assert obs.dtype == np.float32 and obs in envs.observation_space
    assert set(info) >= {"t", "_t", "energy", "voltage"}


@pytest.mark.parametrize("kw", [{}, {"fidelity": "realistic", "randomize": True},
                                {"randomize": "measured"}])
def test_each_lane_is_the_single_environment_bit_for_bit(kw):
    """Short episodes and pushy actions: lanes end (arm limit, time limit) and are reset at
    different steps, each from its own generator, with its own randomized plant."""
    n, steps, seed = 5, 90, 11
    acts = (np.random.default_rng(0).uniform(-1, 1, (steps, n, 1)) * 0.8 + 0.4).astype(
        np.float32)
    kw = {"t_final": 0.3, **kw}
    vec = vector_run("furuta/SwingUp-v0", n, seed, acts, **kw)
    singles = single_runs("furuta/SwingUp-v0", [seed + i for i in range(n)], acts, **kw)
    assert_lanes_match(vec, singles, range(n))
    ends = sum(int(np.sum(te | tr)) for _, _, te, tr in vec)
    assert ends >= 2 * n  # the lanes really went through resets
    assert any(np.any(te) for _, _, te, _ in vec) and any(np.any(tr) for _, _, _, tr in vec)


def test_lanes_stepped_in_parallel_threads_are_the_single_environment():
    n, steps, seed = PARALLEL_FROM + 44, 40, 3
    acts = np.random.default_rng(1).uniform(-1, 1, (steps, n, 1)).astype(np.float32)
    envs = gym.make_vec("furuta/Balance-v0", num_envs=n)
    assert len(envs.unwrapped._lanes.groups) == min(num_threads(), n // 16)
    vec = vector_run("furuta/Balance-v0", n, seed, acts)
    lanes = [0, 1, n // 2, n - 1]
    singles = single_runs("furuta/Balance-v0", [seed + i for i in lanes], acts[:, lanes])
    assert_lanes_match(vec, singles, lanes)


def test_same_step_autoreset_gives_the_final_observation():
    n, steps = 3, 60
    acts = np.full((steps, n, 1), 0.3, np.float32)
    nxt = vector_run("furuta/SwingUp-v0", n, 0, acts, t_final=0.2)
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=n, t_final=0.2,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    envs.reset(seed=0)
    k_end = next(k for k, (_, _, te, tr) in enumerate(nxt) if np.any(te | tr))
    for k in range(1, k_end + 1):
        obs, r, te, tr, info = envs.step(acts[k - 1])
    done = te | tr
    assert np.array_equal(done, nxt[k_end][2] | nxt[k_end][3]) and np.all(done)
    for i in np.flatnonzero(done):
        assert info["_final_obs"][i] and np.array_equal(info["final_obs"][i], nxt[k_end][0][i])
        assert info["final_info"]["metrics"][i]["t_end"] == pytest.approx(0.2)
    # the returned observation is already the next episode's first: NEXT_STEP's one step later
    assert np.array_equal(obs, nxt[k_end + 1][0])
    assert np.array_equal(r, nxt[k_end][1])


def test_disabled_autoreset_and_the_reset_mask():
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=2, t_final=0.05,
                        autoreset_mode="Disabled")
    envs.reset(seed=0)
    for _ in range(5):
        _, _, te, tr, _ = envs.step(np.zeros((2, 1), np.float32))
    assert np.all(tr)
    with pytest.raises(ValueError, match="reset_mask"):
        envs.step(np.zeros((2, 1), np.float32))
    before = envs.unwrapped.states
    obs, _ = envs.reset(options={"reset_mask": np.array([True, False])})
    after = envs.unwrapped.states
    assert np.array_equal(after[1], before[1]) and not np.array_equal(after[0], before[0])
    with pytest.raises(ValueError, match="reset_mask"):
        envs.step(np.zeros((2, 1), np.float32))  # lane 1 has still ended
    envs.reset(options={"reset_mask": np.array([False, True])})
    envs.step(np.zeros((2, 1), np.float32))


def test_seeds_lists_and_metrics_in_the_info():
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=3, t_final=0.05)
    a, _ = envs.reset(seed=[4, 9, 4])
    assert np.array_equal(a[0], a[2]) and not np.array_equal(a[0], a[1])
    b, _ = envs.reset(seed=4)
    single, _ = gym.make("furuta/SwingUp-v0").reset(seed=5)
    assert np.array_equal(b[0], a[0]) and np.array_equal(b[1], single)
    for _ in range(5):
        _, _, _, tr, info = envs.step(np.zeros((3, 1), np.float32))
    assert np.all(tr) and np.all(info["_metrics"])
    assert info["metrics"][1]["t_end"] == pytest.approx(0.05)


@pytest.mark.parametrize("kw, name", [
    ({"num_envs": 0}, "num_envs"), ({"autoreset_mode": "later"}, "autoreset_mode"),
    ({"rate": 0.0}, "rate"), ({"render_mode": "human"}, "render_mode"),
])
def test_bad_vector_options(kw, name):
    kw = {"num_envs": 2, **kw}
    with pytest.raises(ValueError, match=name):
        gym.make_vec("furuta/SwingUp-v0", **kw)


def test_bad_vector_actions():
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=2)
    with pytest.raises(EnvOptionError, match="reset"):
        envs.step(np.zeros((2, 1), np.float32))
    envs.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        envs.step(np.array([[0.0], [np.inf]], np.float32))
    with pytest.raises(ValueError, match="shape"):
        envs.step(np.zeros((3, 1), np.float32))


def test_vector_frames():
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=2, render_mode="rgb_array")
    envs.reset(seed=0)
    frames = envs.render()
    assert len(frames) == 2 and frames[0].shape == (400, 400, 3)


def test_the_lanes_are_gymnasiums_own_sync_vector_env():
    """Gymnasium's ``SyncVectorEnv`` of single environments (its seeding, its NEXT_STEP
    autoreset) and the compiled lanes give the same arrays, step for step."""
    n, kw = 3, {"t_final": 0.15, "randomize": True}
    sync = gym.make_vec("furuta/SwingUp-v0", num_envs=n, vectorization_mode="sync", **kw)
    lanes = gym.make_vec("furuta/SwingUp-v0", num_envs=n, **kw)
    assert isinstance(sync, gym.vector.SyncVectorEnv)
    a, _ = sync.reset(seed=21)
    b, _ = lanes.reset(seed=21)
    assert np.array_equal(a, b)
    resets = 0
    for x in np.random.default_rng(5).uniform(-1, 1, (60, n, 1)).astype(np.float32):
        got = sync.step(x)
        want = lanes.step(x)
        for g, w in zip(got[:4], want[:4], strict=True):
            assert np.array_equal(g, w)
        resets += int(np.sum(got[2] | got[3]))
    assert resets >= n


def test_the_kernel_makes_the_starts_numpy_makes_from_the_same_draws():
    """A reset in DRAW mode (the kernel turns five raw PCG64 draws into the start and the noise
    seed) is bit for bit the reset whose numbers numpy's ``Generator.random`` drew."""
    from gymnasium.utils import seeding

    from furuta.envs.config import make_config
    from furuta.envs.kernel import DRAW, IO_MODE, RESET, STEP
    from furuta.envs.lanes import Lanes

    config = make_config(fidelity="realistic", init="upright")  # noise, so its seed matters
    banks = [Lanes(config, 8), Lanes(config, 8)]
    idx = np.array([0, 3, 7])
    gens = [[seeding.np_random(s)[0] for s in (5, 6, 7)] for _ in banks]
    for bank, g, in_kernel, mode in zip(banks, gens, (True, False), (DRAW, RESET), strict=True):
        bank.prepare_resets(idx, g, in_kernel=in_kernel)
        assert (bank.io[IO_MODE, idx] == mode).all()
        bank.run()
        assert (bank.io[IO_MODE, idx] == STEP).all()  # a reset lane steps next
    assert np.array_equal(banks[0].x, banks[1].x) and banks[0].x[:, idx].any()
    assert np.array_equal(banks[0].rng, banks[1].rng)
    assert np.array_equal(banks[0].obs, banks[1].obs)
    # the starts lie in the configuration's box, and both ways took the same draws
    low, high = config.init_low[:, None], config.init_high[:, None]
    assert ((banks[0].x[:, idx] >= low) & (banks[0].x[:, idx] <= high)).all()
    assert all(a.bit_generator.state == b.bit_generator.state
               for a, b in zip(*gens, strict=True))


def test_the_cut_between_two_threads_follows_the_lag_and_changes_no_result():
    from furuta.envs.lanes import CUT_STEP

    n, steps, seed = 512, 30, 2
    acts = np.random.default_rng(4).uniform(-1, 1, (steps, n, 1)).astype(np.float32)
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=n)
    lanes = envs.unwrapped._lanes
    if len(lanes.groups) != 2:
        pytest.skip("needs two kernel threads")
    cut = lanes.groups[0][1]
    lanes._balance(1e-3, 2e-4)  # the pool's group ended 0.2 ms after this thread's
    moved = lanes.groups[0][1]
    assert moved > cut and (moved - cut) % CUT_STEP == 0 and moved - cut <= n // 8
    for _ in range(50):  # a pool thread always late: this thread takes at most three quarters
        lanes._balance(1e-3, 1e-3)
    assert lanes.groups[0][1] <= 3 * n // 4 + CUT_STEP
    for _ in range(50):
        lanes._balance(1e-3, -1e-3)
    assert lanes.groups[0][1] >= n // 4 - CUT_STEP
    assert lanes.groups[0][0] == 0 and lanes.groups[1] == (lanes.groups[0][1], n)
    # stepping with the cut far from the middle, and moving, gives the same lanes
    obs, _ = envs.reset(seed=seed)
    rows = [obs]
    for a in acts:
        rows.append(envs.step(a)[0])
    ref = vector_run("furuta/SwingUp-v0", n, seed, acts)
    assert all(np.array_equal(r, v[0]) for r, v in zip(rows, ref, strict=True))


def test_the_vector_info_is_each_lanes_single_info():
    """The info's arrays (made in one compiled call) hold each lane's single-environment info,
    with their masks: all lanes after a step, the reset ones after ``reset(reset_mask)``, the
    ended ones in SAME_STEP's ``final_info``, which shares no array with the step's info."""
    n, seed = 3, 7
    envs = gym.make_vec("furuta/SwingUp-v0", num_envs=n, t_final=0.05,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    singles = [gym.make("furuta/SwingUp-v0", t_final=0.05).unwrapped for _ in range(n)]
    envs.reset(seed=seed)
    for i, env in enumerate(singles):
        env.reset(seed=seed + i)
    a = np.array([[0.5], [-0.2], [1.0]], np.float32)
    for _ in range(4):
        _, _, _, _, info = envs.step(a)
        ones = [env.step(a[i])[4] for i, env in enumerate(singles)]
    assert list(info)[:8] == ["t", "_t", "voltage", "_voltage", "energy", "_energy", "step",
                              "_step"]
    assert info["step"].dtype == np.int64 and info["_t"].dtype == np.bool_
    for i, one in enumerate(ones):
        assert [info[k][i] for k in ("t", "voltage", "energy", "step")] == \
            [one[k] for k in ("t", "voltage", "energy", "step")]
    assert all(info["_" + k].all() for k in ("t", "voltage", "energy", "step"))
    _, _, te, tr, info = envs.step(a)  # the fifth step ends every lane (t_final = 0.05 s)
    assert (te | tr).all() and info["_t"].all()
    final = info["final_info"]
    assert final["_t"].all() and final["_metrics"].all()
    assert not any(final[k] is info[k] or np.shares_memory(final[k], info[k])
                   for k in ("t", "_t", "step", "_step"))
    _, info = envs.reset(options={"reset_mask": np.array([False, True, False])})
    assert info["_t"].tolist() == [False, True, False] == info["_step"].tolist()
    assert info["t"][1] == 0.0 and info["step"][1] == 0
