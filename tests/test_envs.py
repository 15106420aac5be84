"""The gymnasium envs: registration, spaces, determinism, bad input."""

import gymnasium as gym
import numpy as np
import pytest

import rapolicy_ray  # noqa: F401  registers the envs
from rapolicy_ray.envs import EnvConfig, make_env
from rapolicy_ray.envs.robot import RobotEnv

from .conftest import ALL_TASKS

ENV_IDS = ["rapolicy/PlugCharger-v0", "rapolicy/PickBanana-v0", "rapolicy/StackBlocks-v0",
           "rapolicy/WipeWhiteboard-v0", "rapolicy/FiveTask-v0"]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_and_observations_match_spaces(env_id):
    env = gym.make(env_id, config=EnvConfig(image_size=48))
    try:
        obs, info = env.reset(seed=3)
        assert env.observation_space.contains(obs), {k: getattr(v, "shape", v) for k, v in obs.items()}
        for _ in range(3):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            assert env.observation_space.contains(obs)
        assert obs["wrist_rgb"].shape == (48, 48, 3) and obs["wrist_rgb"].dtype == np.uint8
        # Both cameras actually see something, and they see different things.
        assert obs["scene_rgb"].std() > 5 and obs["wrist_rgb"].std() > 5
        assert not np.array_equal(obs["scene_rgb"], obs["wrist_rgb"])
        assert isinstance(env.unwrapped, RobotEnv)
    finally:
        env.close()


@pytest.mark.parametrize("task", ALL_TASKS)
def test_state_only_mode_observes_privileged_state(task, state_env):
    env = state_env(task)
    obs, info = env.reset(seed=0)
    assert "wrist_rgb" not in obs and obs["state"].shape == (env.task.state_dim,)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs["state"], info["privileged"])


@pytest.mark.parametrize("task", ["plug-charger", "wipe-whiteboard", "five-task"])
def test_same_seed_same_episode_bit_for_bit(task):
    actions = np.random.default_rng(0).uniform(-1, 1, (12, 5))
    runs = []
    for _ in range(2):
        env = make_env(task, image_size=32)
        obs, _ = env.reset(seed=11)
        frames = [obs["scene_rgb"].copy(), obs["wrist_rgb"].copy()]
        states = [obs["proprio"].copy()]
        for a in actions:
            obs, _, _, _, info = env.step(a)
            frames += [obs["scene_rgb"].copy(), obs["wrist_rgb"].copy()]
            states += [obs["proprio"].copy(), info["privileged"].copy()]
        env.close()
        runs.append((np.stack(frames), np.concatenate(states)))
    assert np.array_equal(runs[0][0], runs[1][0])
    assert np.array_equal(runs[0][1], runs[1][1])
    # A reused env resets to the same start state too (no state leaks across episodes).
    env = make_env(task, render=False)
    a = env.reset(seed=11)[1]["privileged"]
    env.step(actions[0])
    b = env.reset(seed=11)[1]["privileged"]
    c = env.reset(seed=12)[1]["privileged"]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_five_task_prompt_from_seed_or_option(state_env):
    env = state_env("five-task")
    seen = {env.reset(seed=s)[1]["prompt"] for s in range(40)}
    assert seen == set(range(5))
    obs, info = env.reset(seed=0, options={"prompt": 3})
    assert info["prompt"] == 3 and obs["instruction"] == "Stack the yellow block on top of the green block."
    obs, info = env.reset(seed=0, options={"prompt": "Put the lemon into the basket."})
    assert info["prompt"] == 0
    with pytest.raises(ValueError, match="prompts 0..4"):
        env.reset(seed=0, options={"prompt": 5})
    with pytest.raises(ValueError, match="valid prompts"):
        env.reset(seed=0, options={"prompt": "put the banana into the basket"})


def test_bad_actions_raise_with_the_expected_shape(state_env):
    env = state_env("stack-blocks")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        env.step(np.zeros(4))
    with pytest.raises(ValueError, match=r"shape \(5,\)"):
        env.step(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0, np.nan, 0, 0, 0]))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.array([0, 0, np.inf, 0, 0]))


def test_out_of_range_actions_are_clipped_and_counted(state_env):
    env = state_env("stack-blocks")
    env.reset(seed=0)
    tcp0 = env.sim.tcp.copy()
    _, _, _, _, info = env.step(np.array([5.0, 0, 0, 0, -3.0]))
    assert info["clipped"] == 2 and info["clip_count"] == 2
    moved = env.sim.tcp[0] - tcp0[0]
    assert 0.012 < moved < env.config.pos_limit + 1e-3  # one full step, not five
    _, _, _, _, info = env.step(np.array([0.5, 0, 0, 0, 0]))
    assert info["clipped"] == 0 and info["clip_count"] == 2


def test_unknown_task_and_bad_config_name_the_fix():
    with pytest.raises(ValueError, match="Did you mean 'plug-charger'"):
        make_env("plug-chargr")
    with pytest.raises(ValueError, match="Valid: .*plug-charger"):
        make_env("open-drawer")
    with pytest.raises(ValueError, match="image_size must be a positive"):
        EnvConfig(image_size=0)
    with pytest.raises(ValueError, match="whole number of timesteps"):
        EnvConfig(timestep=0.003)


def test_time_limit_truncates(state_env):
    env = state_env("pick-banana", max_steps=4)
    env.reset(seed=0)
    flags = [env.step(np.zeros(5))[2:4] for _ in range(4)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])


@pytest.mark.parametrize("h", [0.0, 0.5])
def test_the_gripper_is_binary_at_0_and_a_schmitt_trigger_with_a_dead_band(state_env, h):
    """Issue 43: with ``gripper_hysteresis`` h, a closed gripper opens only at or below -h and an open one closes only
    above +h; at 0 every command past 0 switches it (the paper's robot)."""
    env = state_env("pick-banana", gripper_hysteresis=h)
    env.reset(seed=0)
    seen = []
    for grip in (0.3, 0.9, -0.3, -0.7, 0.3, 0.0, 0.9):
        env.step(np.array([0, 0, 0, 0, grip]))
        seen.append(env.sim.gripper_commanded_closed)
    want = {0.0: [True, True, False, False, True, False, True],
            0.5: [False, True, True, False, False, False, True]}[h]
    assert seen == want
    with pytest.raises(ValueError, match="gripper_hysteresis must be in"):
        EnvConfig(gripper_hysteresis=1.0)
