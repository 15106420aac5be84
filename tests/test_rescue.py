"""A rescue that completes (``OperatorConfig.rescue_completes``, issue 43): on pick-banana a take-over from the
reach lasts until the banana is held and lifted, where the default one hands it back at the touch of the grasp."""

import numpy as np
import pytest

from rapolicy_ray.experts.operator import OperatorConfig, SimulatedOperator
from rapolicy_ray.experts.pick_place import LIFTED

IDLE = np.array([0.0, 0.0, 0.0, 0.0, -1.0], np.float32)  # a policy that waits, its gripper open


def _first_rescue(env, config: OperatorConfig, seed: int = 0) -> tuple[int, bool, float]:
    """The first take-over of an idle policy: its length in control steps, and at the hand-back whether the banana
    was held and how far (m) above its rest."""
    env.reset(seed=seed)
    op = SimulatedOperator(env, config, seed=seed)
    rest = float(env.sim.pos("banana")[2])
    steps = 0
    for t in range(400):  # longer than an episode
        if t % env.task.chunk_len == 0:
            op.begin_decision()
        action, by_operator = op.act(IDLE)
        if steps and not by_operator:
            return steps, env.sim.grasped("banana"), float(env.sim.pos("banana")[2]) - rest
        steps += by_operator
        env.step(action)
    raise AssertionError(f"no hand-back within the episode ({steps} operator steps)")


@pytest.mark.parametrize("completes", [False, True])
def test_a_rescue_from_the_reach_hands_back_lifted_only_when_it_completes(state_env, completes):
    env = state_env("pick-banana")
    config = OperatorConfig(rescue_completes=completes)
    steps, held, rise = _first_rescue(env, config)
    assert held, (steps, held, rise)
    if completes:  # handed back with the banana off the table
        assert rise >= LIFTED, (steps, rise)
    else:  # handed back at the touch of the grasp, the lift left to the policy
        assert rise < 0.01 and steps <= config.takeover_steps, (steps, rise)


@pytest.mark.parametrize("completes", [False, True])
def test_a_caught_release_is_carried_on_past_safety_only_when_the_rescue_completes(state_env, completes):
    """The person-like operator hands back once the danger is past (``handback_when_safe``): for a caught release,
    at once, the banana still held. A rescue that completes overrides that and carries on to its sub-goal."""
    from .test_experts_operator import _banana_lifted

    env = state_env("pick-banana")
    _banana_lifted(env, seed=3)
    op = SimulatedOperator(env, OperatorConfig(catch_release=True, handback_when_safe=True,
                                               rescue_completes=completes), seed=3)
    op.begin_decision()
    steps = 0
    for _ in range(200):
        action, by_operator = op.act(IDLE)  # the policy would open the hand mid-air: caught again at each hand-back
        if (steps and not by_operator) or op.takeovers > 1:
            break
        steps += by_operator
        env.step(action)
    assert op.reasons[0] == "letting go away from the placement"
    if completes:  # carried on to the basket and let go there: no second catch, the banana placed
        assert op.takeovers == 1 and not env.sim.grasped("banana") and steps > 20, (steps, op.reasons)
    else:  # handed back held once carried again, before the 20 steps of a take-over, and caught again
        assert op.takeovers == 2 and steps < op.config.takeover_steps // 2, (steps, op.reasons)
