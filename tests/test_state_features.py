"""The state preset's goal-relative features: every task's layout against the simulator, and the policy around them."""

import math

import numpy as np
import pytest

from rapolicy_ray.envs import TASKS, EnvConfig, make_env
from rapolicy_ray.experts import make_expert
from rapolicy_ray.policy.config import EncoderConfig, preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.policy.state_features import geometry_of, hand_frame_positions, relative_geometry, state_features

# Per task, what the features must equal, read from the simulator by body name: position pairs (from, to, dims)
# and heading pairs (from, to); "hand" is the TCP.
EXPECTED = {
    "plug-charger": ([("hand", "charger", 3), ("charger", "socket", 2)], [("charger", "socket")]),
    "pick-banana": ([("hand", "banana", 3), ("banana", "basket", 3)], [("hand", "banana")]),
    "stack-blocks": ([("hand", "yellow_block", 3), ("hand", "green_block", 3), ("yellow_block", "green_block", 3)],
                     [("yellow_block", "green_block")]),
    "wipe-whiteboard": ([("hand", "eraser", 3), ("eraser", "board", 3)], []),
}
# five-task: per prompt, the named object's relations (the basket has no heading: the object's own, a constant).
FIVE = [("lemon", "basket"), ("yellow_block", "basket"), ("green_block", "basket"), ("yellow_block", "green_block"),
        ("green_block", "yellow_block")]
CASES = [(task, None) for task in sorted(EXPECTED)] + [("five-task", k) for k in range(len(FIVE))]


def expected(task, prompt):
    if task != "five-task":
        return EXPECTED[task]
    o, t = FIVE[prompt]
    return [("hand", o, 3), (o, t, 3)], [("hand", o), (o, o if t == "basket" else t)]


def sim_pos(sim, name):
    return np.asarray(sim.tcp if name == "hand" else sim.pos(name))


def sim_yaw(sim, name):
    return sim.tcp_yaw if name == "hand" else sim.yaw(name)


@pytest.mark.parametrize("task,prompt", CASES)
def test_each_tasks_layout_matches_the_simulator_mid_episode(task, prompt):
    env = make_env(task, EnvConfig(render=False))
    expert = make_expert(env, seed=3)
    obs, _ = env.reset(seed=3, options=None if prompt is None else {"prompt": prompt})
    expert.reset(3)
    for _ in range(12):  # the hand and the objects away from where they start
        obs, *_ = env.step(expert.act())
    pos, ang = relative_geometry(geometry_of(task), obs["state"][None], obs["proprio"][None])
    pairs, headings = expected(task, prompt)
    want = np.concatenate([(sim_pos(env.sim, b) - sim_pos(env.sim, a))[:d] for a, b, d in pairs])
    np.testing.assert_allclose(pos[0], want, atol=1e-5)
    dyaw = [sim_yaw(env.sim, b) - sim_yaw(env.sim, a) for a, b in headings]
    np.testing.assert_allclose(ang[0], np.ravel([[math.sin(d), math.cos(d)] for d in dyaw]), atol=1e-5)
    env.close()


@pytest.mark.parametrize("task,prompt", CASES)
def test_the_hand_frame_positions_are_the_world_offsets_seen_from_the_turned_hand(task, prompt):
    """What the wrist camera sees (the pretraining's hand-frame targets): each offset's xy turned by minus the
    TCP's yaw, read from the simulator; lengths kept."""
    env = make_env(task, EnvConfig(render=False))
    expert = make_expert(env, seed=4)
    obs, _ = env.reset(seed=4, options=None if prompt is None else {"prompt": prompt})
    expert.reset(4)
    for _ in range(12):
        obs, *_ = env.step(expert.act())
    yaw = env.sim.tcp_yaw
    c, s = math.cos(yaw), math.sin(yaw)
    want = []
    for a, b, d in expected(task, prompt)[0]:
        v = sim_pos(env.sim, b) - sim_pos(env.sim, a)
        want += [c * v[0] + s * v[1], -s * v[0] + c * v[1], *v[2:d]]
    got = hand_frame_positions(task, obs["state"][None], obs["proprio"][None])[0]
    np.testing.assert_allclose(got, want, atol=1e-5)
    world, _ = relative_geometry(geometry_of(task), obs["state"][None], obs["proprio"][None])
    np.testing.assert_allclose(np.linalg.norm(got), np.linalg.norm(world[0]), rtol=1e-5)
    env.close()


def test_a_hand_turned_a_quarter_sees_the_world_x_axis_on_its_minus_y():
    state = np.zeros((1, 10), np.float32)
    state[0, 0:3], state[0, 6:8] = (0.1, 0.0, 0.0), (0.1, 0.05)  # charger 10 cm along x; socket 5 cm beyond in y
    proprio = np.zeros((1, 11), np.float32)
    proprio[0, 3:5] = (1.0, 0.0)  # the hand's yaw 90 deg (sin, cos)
    np.testing.assert_allclose(hand_frame_positions("plug-charger", state, proprio)[0], [0, -0.1, 0, 0.05, 0],
                               atol=1e-7)


def test_the_squashed_positions_resolve_millimetres_and_saturate_far_away():
    state = np.zeros((2, 10), np.float32)
    state[:, 4] = state[:, 9] = 1.0  # headings 0
    state[0, 6], state[1, 6] = 0.001, 0.2  # socket 1 mm and 20 cm from the charger along x
    f = state_features("plug-charger", 0.005, state, np.zeros((2, 11), np.float32))
    assert f.shape == (2, 10 + 5 + 2 + 5)
    squashed_x = f[:, 10 + 5 + 2 + 3]  # tanh of charger -> socket x
    assert squashed_x[0] == pytest.approx(math.tanh(0.2), rel=1e-5)
    assert squashed_x[1] == pytest.approx(1.0, abs=1e-6)
    assert f[1, 13] == pytest.approx(0.2)  # the unsquashed relative position is kept beside it
    np.testing.assert_array_equal(state_features("plug-charger", None, state, None), state)


def test_a_relative_state_policy_acts_saves_and_loads_with_its_features(tmp_path):
    task = "pick-banana"
    cfg = preset("state-rel").policy
    policy = Policy.build(task, 10, cfg, state_dim=TASKS[task].state_dim)
    assert policy.feature_dim == 9 + 6 + 2 + 6
    env = make_env(task, EnvConfig(render=False))
    obs, _ = env.reset(seed=0)
    z = np.zeros((10, 5), np.float32)
    loaded = Policy.load(policy.save(tmp_path / "p"))
    assert loaded.feature_dim == policy.feature_dim and loaded.config.encoder.relative_scale == 0.005
    np.testing.assert_array_equal(loaded.act(obs, z), policy.act(obs, z))
    env.close()


def test_a_scale_on_the_vision_encoder_or_below_zero_is_refused():
    with pytest.raises(ValueError, match="needs kind 'state'"):
        EncoderConfig(kind="vision", relative_scale=0.005)
    with pytest.raises(ValueError, match="above 0"):
        EncoderConfig(kind="state", relative_scale=0.0)


def test_the_state_rel_train_preset_is_the_state_learner_on_the_relative_features():
    from rapolicy_ray.config.train_config import train_preset

    rel, state = train_preset("state-rel"), train_preset("state")
    assert rel.start_preset().policy.encoder.relative_scale == 0.005
    assert state.start_preset().policy.encoder.relative_scale is None
    assert rel.learner == state.learner and rel.budget == state.budget


def test_the_wide_preset_is_state_rel_with_a_wider_deeper_actor_and_the_same_learner(tmp_path):
    from rapolicy_ray.config.train_config import train_preset

    wide, rel = train_preset("state-rel-wide"), train_preset("state-rel")
    w, r = wide.start_preset().policy, rel.start_preset().policy
    assert w.encoder == r.encoder and (w.actor.hidden, w.actor.blocks) == (512, 3) != (r.actor.hidden, r.actor.blocks)
    assert wide.learner == rel.learner and wide.start_preset().sft == rel.start_preset().sft
    policy = Policy.build("pick-banana", 10, w, state_dim=TASKS["pick-banana"].state_dim)
    small = Policy.build("pick-banana", 10, r, state_dim=TASKS["pick-banana"].state_dim)
    sizes = [sum(t.numel() for t in p.actor.parameters()) for p in (policy, small)]
    assert sizes[0] > 4 * sizes[1]
    loaded = Policy.load(policy.save(tmp_path / "p"))
    assert loaded.config.actor.hidden == 512
