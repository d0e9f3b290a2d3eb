"""A project controller acting in an environment (furuta.envs.expert.Expert): fed its actions,
the environment runs that controller's closed loop of ``furuta.simulate``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils import seeding

import furuta
import furuta.envs  # noqa: F401  (registers the environments)
from furuta.control.supervisor import MODE_BALANCE
from furuta.envs.expert import Expert

RATE = 500.0


def episode(env, expert, seed: int, x0, n: int):
    obs, _ = env.reset(seed=seed, options={"state": x0})
    expert.reset()
    volts, states, modes = [], [env.unwrapped.state], []
    for _ in range(n):
        obs, _, term, trunc, info = env.step(expert(obs))
        volts.append(info["voltage"])
        states.append(env.unwrapped.state)
        modes.append(expert.mode)
        if term or trunc:
            break
    return np.array(volts), np.array(states), modes


def noise_seed(seed: int) -> int:
    g = seeding.np_random(seed)[0]  # what a reset draws: the start, then the noise seed
    g.random(4)
    return int(g.bit_generator.random_raw())


# noise, a filter and a delay line, but no encoder counts: a round-off of the action's scaling
# could flip a count (where, depends on the last bits of the machine's arithmetic)
NOISY = furuta.Sensors(filter=True, noise_theta=1e-3, noise_alpha=1e-3, delay=1)


@pytest.mark.parametrize("chain", ["ideal", "noisy"])
def test_the_expert_is_its_controllers_simulate_run(chain):
    env = gym.make("furuta/SwingUp-v0", rate=RATE, t_final=3.0, arm_limit=0.0,
                   **({"sensors": NOISY} if chain == "noisy" else {}))
    cfg = env.unwrapped.config
    expert = Expert(env, "tecs-energy+lqr")
    x0 = [0.0, 0.3, 0.0, 0.0]
    n = int(3.0 * RATE)
    volts, states, modes = episode(env, expert, 4, x0, n)
    ref = furuta.simulate(params=cfg.params, controller=expert.controller, x0=x0, t_final=3.0,
                          rate=RATE, substeps=cfg.substeps, sensors=cfg.sensors,
                          seed=noise_seed(4))
    # the action is volts / v_max, scaled back by the environment: equal to round-off
    np.testing.assert_allclose(volts, ref.voltage[:n], rtol=0, atol=1e-6)
    np.testing.assert_allclose(states, ref.x, rtol=0, atol=1e-6)
    caught = ref.metrics["caught_at"]
    assert caught is not None and modes.index(MODE_BALANCE) == round(caught * RATE)


def test_a_planned_controller_is_refused_by_name_and_runs_when_planned():
    env = gym.make("furuta/SwingUp-v0", rate=RATE)
    with pytest.raises(ValueError, match="planned before the run"):
        Expert(env, "traj+lqr")
    with pytest.raises(ValueError, match="carrying its model"):
        Expert(env, furuta.Supervisor(swing=furuta.TECS(), balance=None))
    from furuta.studies.optimal.tracking import traj_lqr_controller  # CasADi: this test only

    cfg = env.unwrapped.config
    expert = Expert(env, traj_lqr_controller(cfg.preset_params, rate=RATE, sensors=cfg.sensors))
    _, states, modes = episode(env, expert, 0, [0.0, 0.0, 0.0, 0.0], int(2.0 * RATE))
    k = modes.index(MODE_BALANCE)  # caught within the plan's time, then held upright
    assert k < RATE and abs(abs(states[-1, 1]) - np.pi) < 0.05


def test_a_python_controller_is_an_expert_too():
    env = gym.make("furuta/SwingUp-v0", rate=RATE, t_final=0.5)
    expert = Expert(env, "toypd")
    volts, _, _ = episode(env, expert, 0, [0.2, 0.1, 0.0, 0.0], 10)
    pd = expert.controller.swing.controller
    # a 100 Hz controller at 500 Hz: called at samples 0 and 5, its voltage held in between
    assert pd.calls == 2 and np.all(volts[:5] == volts[0]) and np.all(volts[5:] == volts[5])
    assert volts[0] == pytest.approx(1.0 - 2.0 * 0.2, abs=0.01)


def test_the_shipped_policy_swings_up_the_virtual_qube_through_the_hardware_environment():
    """``furuta/SwingUpHardware-v0`` on the virtual QUBE (fake clock): the policy, called at
    100 Hz inside the 500 Hz loop with its LQR catch, swings up and balances."""
    from furuta.hardware import FakeClock  # the hardware layer only here

    env = gym.make("furuta/SwingUpHardware-v0", clock=FakeClock(), rate=RATE, t_final=3.0,
                   fidelity="realistic")
    expert = Expert(env, "policy+lqr")
    obs, _ = env.reset(seed=0)
    expert.reset()
    modes = []
    while True:
        obs, _, terminated, truncated, info = env.step(expert(obs))
        modes.append(expert.mode)
        if terminated or truncated:
            break
    assert info["stop_reason"] == "t_final" and info["metrics"]["balanced"]
    assert modes.index(MODE_BALANCE) < RATE  # caught within the first second
    env.close()
