"""The person-like operator: late, sometimes looking away, imprecise, handing back once the danger is past."""

import numpy as np
import pytest

from rapolicy_ray.cli import build_parser, train_config_from_args
from rapolicy_ray.experts.operator import OPERATOR_PRESETS, OperatorConfig, SimulatedOperator
from rapolicy_ray.experts.plug import MISALIGNED

HOLD = np.array([0, 0, 0, 0, 1], np.float32)  # the policy holds still, gripper closed


def slipped_over_socket(env, config: OperatorConfig, seed: int = 3) -> SimulatedOperator:
    """The expert brings the prong to about 8 mm above the socket, then the policy slips 5 mm sideways."""
    env.reset(seed=seed)
    op = SimulatedOperator(env, config, seed=seed)
    expert = op.expert
    for _ in range(100):
        if expert.phase_name == "lower" and env.task.alignment(env.sim)[0] > -0.016:
            break
        env.step(expert.act())
    env.step(np.array([0.005 / env.config.pos_limit, 0, 0, 0, 1], np.float32))
    assert env.task.alignment(env.sim)[1] > 0.003
    return op


def steps_until_take_over(op, env, limit: int = 40, action=HOLD) -> int | None:
    """Control steps (in chunks of the task's horizon) the robot acts before the operator takes over."""
    for k in range(limit):
        if k % env.task.chunk_len == 0:
            op.begin_decision()
        _, by_operator = op.act(action)
        if by_operator:
            return k
        env.step(action)
    return None


def test_a_late_operator_acts_after_its_reaction_time_if_the_danger_is_still_there(state_env):
    env = state_env("plug-charger")
    now = steps_until_take_over(slipped_over_socket(env, OperatorConfig()), env)
    op = slipped_over_socket(env, OperatorConfig(reaction_steps=3))
    late = steps_until_take_over(op, env)
    assert (now, late) == (0, 3) and op.reasons == [MISALIGNED] and op.let_pass == 0


def test_a_slip_the_policy_corrects_during_the_reaction_time_is_left_alone(state_env):
    env = state_env("plug-charger")
    op = slipped_over_socket(env, OperatorConfig(reaction_steps=3))
    back = np.array([-0.005 / env.config.pos_limit, 0, 0, 0, 1], np.float32)
    op.begin_decision()
    _, by_operator = op.act(back)  # sees the slip; the policy moves back over the hole meanwhile
    env.step(back)
    assert not by_operator and env.task.alignment(env.sim)[1] < 0.003
    assert steps_until_take_over(op, env, limit=3) is None
    assert op.takeovers == 0 and op.let_pass == 1


def test_an_inattentive_operator_sees_a_lasting_danger_at_a_later_decision(state_env):
    env = state_env("plug-charger")
    delays = []
    for seed in range(8):
        op = slipped_over_socket(env, OperatorConfig(attention=0.5), seed=3)
        op.reset(seed)  # the person's attention draws come from its own seed
        delays.append(steps_until_take_over(op, env))
    assert None not in delays, delays                 # the danger stays, so it is seen in the end
    assert 0 in delays and max(delays) >= env.task.chunk_len, delays  # at once when watching, later when not
    assert all(d % env.task.chunk_len == 0 for d in delays if d), delays  # noticed when a decision is watched


def test_a_person_hands_back_once_the_prong_is_in_and_the_push_is_the_robots(state_env):
    env = state_env("plug-charger")
    op = slipped_over_socket(env, OperatorConfig(handback_when_safe=True, cooldown_steps=5, takeover_steps=40))
    op.begin_decision()
    steps = 0
    while True:
        action, by_operator = op.act(HOLD)
        if not by_operator:
            break
        env.step(action)
        steps += 1
        assert steps < 40, "the operator never handed back"
    assert steps > 0
    depth, xy, _, _ = env.task.alignment(env.sim)
    assert depth > 0.003 and xy < 0.003 and op.cooldown == 4  # one robot step into its 5 of cool-down
    push = np.array([0, 0, -0.3, 0, 1], np.float32)
    info = {}
    for _ in range(30):
        _, by_operator = op.act(push)
        assert not by_operator
        *_, info = env.step(push)
        if info["success"]:
            break
    assert info["success"]


def test_a_persons_correction_is_scaled_by_speed_and_a_gain_drawn_per_take_over(state_env):
    env = state_env("plug-charger")
    first = {}
    for name, cfg in (("perfect", OperatorConfig()), ("person", OperatorConfig(speed=0.6, gain_std=0.3))):
        op = slipped_over_socket(env, cfg)
        op.begin_decision()
        first[name], _ = op.act(HOLD)
        first[name + "-gain"] = op.gain
    scale = 0.6 * first["person-gain"]
    assert first["person-gain"] != 1.0 and first["perfect-gain"] == 1.0
    assert np.allclose(first["person"][:4], np.clip(first["perfect"][:4] * scale, -1, 1), atol=1e-6)
    assert first["person"][4] == first["perfect"][4]


def test_operator_presets_from_the_command_line():
    parse = build_parser().parse_args
    cfg = train_config_from_args(parse(["train", "--task", "plug-charger", "--preset", "debug",
                                        "--operator", "person", "--set", "operator.attention=0.5"]))
    assert cfg.operator.reaction_steps == OPERATOR_PRESETS["person"].reaction_steps > 0
    assert cfg.operator.attention == 0.5
    with pytest.raises(ValueError, match="person"):
        train_config_from_args(parse(["train", "--task", "plug-charger", "--operator", "persn"]))
    with pytest.raises(ValueError, match="attention must be in"):
        OperatorConfig(attention=0.0)
    with pytest.raises(ValueError, match="reaction_steps"):
        OperatorConfig(reaction_steps=-1)
