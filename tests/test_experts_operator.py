"""Scripted experts succeed; the simulated operator intervenes on bad policies, not on the expert."""

import numpy as np
import pytest

from rapolicy_ray.envs.chunking import execute_chunk
from rapolicy_ray.experts import make_expert
from rapolicy_ray.experts.operator import OperatorConfig, SimulatedOperator

from .conftest import ALL_TASKS, run_expert

SEEDS = range(100, 110)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_expert_succeeds_on_seeded_sample(task, state_env):
    env = state_env(task)
    wins = sum(run_expert(env, seed)[0]["success"] for seed in SEEDS)
    assert wins >= 9, f"{task} expert {wins}/10"


def test_noisy_expert_is_worse_but_still_works(state_env):
    env = state_env("pick-banana")
    clean = [run_expert(env, s)[1] for s in SEEDS]
    noisy = [run_expert(env, s, noise=0.3)[1] for s in SEEDS]
    # Noise makes episodes longer (more decisions) without breaking the controller.
    assert sum(map(len, noisy)) > sum(map(len, clean))
    assert sum(r[-1].info["success"] for r in noisy) >= 8


def random_policy(seed):
    rng = np.random.default_rng(seed)
    return lambda env: rng.uniform(-1, 1, (env.task.chunk_len, 5)).astype(np.float32)


@pytest.mark.parametrize("task", ALL_TASKS)
def test_operator_rarely_on_expert_often_on_random(task, state_env):
    env = state_env(task)
    op = SimulatedOperator(env, OperatorConfig(), seed=0)
    on_expert = 0
    for seed in SEEDS:
        info, results = run_expert(env, seed, operator=op)
        on_expert += any(r.intervened.any() for r in results)
    on_random = 0
    for seed in SEEDS:
        info, results = run_expert(env, seed, operator=op, policy=random_policy(seed))
        on_random += any(r.intervened.any() for r in results)
    assert on_expert <= 1, f"operator took over the expert in {on_expert}/10 episodes"
    assert on_random >= 8, f"operator took over a random policy in only {on_random}/10 episodes"


def test_operator_decisions_are_deterministic_and_replace_actions(state_env):
    env = state_env("stack-blocks")
    masks = []
    for _ in range(2):
        op = SimulatedOperator(env, OperatorConfig(takeover_steps=8), seed=3)
        _, results = run_expert(env, 7, operator=op, policy=random_policy(7))
        masks.append((np.concatenate([r.intervened for r in results]),
                      np.concatenate([r.actions for r in results]), op.reasons))
    assert np.array_equal(masks[0][0], masks[1][0]) and masks[0][0].any()
    assert np.array_equal(masks[0][1], masks[1][1]) and masks[0][2] == masks[1][2]
    # An operator step executes the operator's action: its gripper command differs from a random one.
    acts, mask = masks[0][1], masks[0][0]
    assert np.all(np.isin(acts[mask, 4], [-1.0, 1.0]))


def test_disabled_operator_never_acts(state_env):
    env = state_env("pick-banana")
    op = SimulatedOperator(env, OperatorConfig(enabled=False), seed=0)
    _, results = run_expert(env, 1, operator=op, policy=random_policy(1))
    assert not any(r.intervened.any() for r in results)


def test_operator_takeover_lasts_at_most_m_steps(state_env):
    env = state_env("pick-banana")
    op = SimulatedOperator(env, OperatorConfig(takeover_steps=6, handback_on_subgoal=False), seed=0)
    _, results = run_expert(env, 2, operator=op, policy=random_policy(2))
    mask = np.concatenate([r.intervened[r.valid] for r in results])
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0])))[::2]
    assert len(runs) >= 1 and runs.max() <= 6


def test_chunk_return_and_termination_mask(state_env):
    env = state_env("stack-blocks")
    info, results = run_expert(env, 100)
    last = results[-1]
    assert info["success"] and last.terminated and not last.truncated
    k = last.n_steps - 1
    assert last.rewards[k] == 10.0 and last.rewards[:k].sum() == 0
    assert last.chunk_return == pytest.approx(10.0 * 0.99 ** k)
    assert last.valid[: k + 1].all() and not last.valid[k + 1:].any()
    assert all(r.chunk_return == 0 and r.n_steps == env.task.chunk_len for r in results[:-1])


def test_chunk_shape_is_checked(state_env):
    env = state_env("plug-charger")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(H, 5\)"):
        execute_chunk(env, np.zeros((5, 4)))
    with pytest.raises(ValueError, match="horizon"):
        execute_chunk(env, lambda k: np.zeros(5))


def test_chunk_renders_once_and_matches_step_by_step():
    from rapolicy_ray.envs import make_env

    chunk = np.random.default_rng(0).uniform(-1, 1, (10, 5)).astype(np.float32)
    a, b = make_env("stack-blocks", image_size=32), make_env("stack-blocks", image_size=32)
    a.reset(seed=4)
    b.reset(seed=4)
    renders = []
    original = a._render_cameras
    a._render_cameras = lambda: renders.append(1) or original()
    r = execute_chunk(a, chunk)
    for act in chunk:
        obs_b, *_ = b.step(act)
    assert len(renders) == 1
    assert np.array_equal(r.obs["scene_rgb"], obs_b["scene_rgb"]) and np.array_equal(r.obs["proprio"], obs_b["proprio"])
    a.close()
    b.close()


def test_takeover_near_the_socket_corrects_in_place(state_env):
    """A take-over with the plug held just above the socket re-aligns there and inserts;
    it does not lift back to the carry height (the lesson a policy would learn from it)."""
    from rapolicy_ray.experts import make_expert
    from rapolicy_ray.experts.pick_place import CARRY_Z, LOW_HOVER

    env = state_env("plug-charger")
    env.reset(seed=3)
    expert = make_expert(env, seed=3)
    expert.reset(3)
    seat_z = expert.place_pose()[0][2]
    for _ in range(100):
        if expert.phase_name == "lower" and env.sim.tcp[2] < seat_z + 0.012:
            break
        env.step(expert.act())
    assert expert.phase_name == "lower" and env.sim.tcp[2] < seat_z + 0.012
    # The policy's fault: 5 mm sideways while lowering (misaligned over the hole).
    env.step(np.array([0.005 / env.config.pos_limit, 0, 0, 0, 1], np.float32))
    expert.resync()
    assert expert.correcting and expert.phase_name == "transport"
    heights, info = [], {}
    for _ in range(60):
        _, _, done, _, info = env.step(expert.act())
        heights.append(env.sim.tcp[2])
        if done:
            break
    assert info["success"]
    assert max(heights) < seat_z + LOW_HOVER + 0.01 < CARRY_Z


@pytest.mark.parametrize("risk_height, takes_over", [(0.012, True), (0.002, False)])
def test_misaligned_plug_above_the_socket_is_a_risk_only_within_risk_height(state_env, risk_height, takes_over):
    """The operator's rule: 5 mm off the hole's axis, 5-12 mm above the socket, is "about to fail" for an eager
    operator (the default) and not for one that waits until contact is near (the policy may still correct)."""
    from rapolicy_ray.experts.operator import OperatorConfig, SimulatedOperator

    env = state_env("plug-charger")
    env.reset(seed=3)
    op = SimulatedOperator(env, OperatorConfig(risk_height=risk_height), seed=3)
    expert = op.expert
    for _ in range(100):  # the expert brings the prong down over the hole, to about 8 mm above the socket
        if expert.phase_name == "lower" and env.task.alignment(env.sim)[0] > -0.016:
            break
        env.step(expert.act())
    env.step(np.array([0.005 / env.config.pos_limit, 0, 0, 0, 1], np.float32))  # the policy's 5 mm slip
    depth, xy, _, _ = env.task.alignment(env.sim)
    assert -0.012 < depth < -0.002 and xy > 0.003, (depth, xy)
    op.begin_decision()
    _, by_operator = op.act(np.zeros(5, np.float32))
    assert by_operator == takes_over
    assert op.reasons == (["plug misaligned near the socket"] if takes_over else [])


def test_an_operator_with_a_take_over_limit_stops_rescuing(state_env):
    env = state_env("plug-charger")
    counts = {}
    for limit in (None, 1):
        op = SimulatedOperator(env, OperatorConfig(max_takeovers=limit), seed=0)
        takeovers, successes = [], 0
        for seed in range(4):
            # A policy that pushes the plug sideways every step: the operator must step in again and again.
            info, _ = run_expert(env, seed, operator=op,
                                 policy=lambda e: np.tile(np.array([[0.4, 0.3, -0.2, 0.0, 1.0]], np.float32), (5, 1)))
            takeovers.append(op.takeovers)
            successes += bool(info["success"])
        counts[limit] = (takeovers, successes)
    assert max(counts[1][0]) == 1 and min(counts[None][0]) >= 2, counts
    assert counts[1][1] == 0, counts  # left alone after its one rescue, the pushing policy fails


def test_a_slower_operator_moves_at_a_fraction_of_the_expert_and_keeps_its_gripper(state_env):
    moves = {}
    for speed in (1.0, 0.5):
        env = state_env("pick-banana")
        env.reset(seed=2)
        op = SimulatedOperator(env, OperatorConfig(speed=speed), seed=2)
        op.begin_decision()
        op._take_over("test", op.expert.observed_progress())
        action, by_operator = op.act(np.zeros(5, np.float32))
        assert by_operator
        moves[speed] = action
    assert np.allclose(moves[0.5][:4], 0.5 * moves[1.0][:4]) and moves[0.5][4] == moves[1.0][4]
    assert np.abs(moves[1.0][:3]).max() > 0.1  # the expert was moving, so the scale shows
    with pytest.raises(ValueError, match="speed must be in"):
        OperatorConfig(speed=0.0)


def _banana_lifted(env, seed):
    """The expert has grasped the banana and lifted it 2 cm (still far from the basket)."""
    from rapolicy_ray.envs.tasks.banana import RADIUS

    env.reset(seed=seed)
    expert = make_expert(env)
    expert.reset(seed=seed)
    for _ in range(200):
        env.step(expert.act())
        if env.sim.grasped("banana") and env.sim.pos("banana")[2] > RADIUS + 0.02:
            return
    raise AssertionError("the expert never lifted the banana")


@pytest.mark.parametrize("catch", [False, True])
def test_catch_release_takes_over_the_step_a_held_object_would_be_let_go(state_env, catch):
    env = state_env("pick-banana")
    _banana_lifted(env, seed=3)
    op = SimulatedOperator(env, OperatorConfig(catch_release=catch), seed=3)
    op.begin_decision()
    let_go = np.array([0.0, 0.0, 0.0, 0.0, -1.0], np.float32)  # the policy opens the gripper mid-air
    action, by_operator = op.act(let_go)
    assert by_operator == catch  # caught on the very step it would open, or not at all
    for _ in range(3):
        env.step(action)
        action, _ = op.act(let_go)
    if catch:
        assert op.reasons == ["letting go away from the placement"]
        assert env.sim.grasped("banana")  # the operator kept it closed
    else:
        assert op.reasons == ["dropped"]  # seen only after the fact
        assert not env.sim.grasped("banana")


@pytest.mark.parametrize("task", ["plug-charger", "pick-banana"])
def test_no_progress_takes_over_at_the_same_control_step_whatever_chunk_the_policy_acts_in(task, state_env):
    """The operator judges progress once per task chunk (H steps): a one-step policy (HIL-SERL) is not taken
    over H times sooner than a chunking one for sitting still."""
    first = {}
    env = state_env(task)
    for h in (env.task.chunk_len, 1):
        env.reset(seed=5)
        op = SimulatedOperator(env, OperatorConfig(watch_risk=False), seed=5)
        step = 0
        while not op.reasons and step < 400:
            r = execute_chunk(env, np.zeros((h, 5), np.float32), op)
            step += r.n_steps
            if r.terminated or r.truncated:
                break
        assert op.reasons[:1] == ["no progress"], (h, op.reasons)
        first[h] = r.intervened.argmax() + step - r.n_steps  # the control step of the first take-over
    assert first[1] == first[env.task.chunk_len], first


def _low_off_axis_steps(env, misaim) -> int:
    """Steps of four plug-charger expert episodes with the prong at the rim but off the hole's axis."""
    from rapolicy_ray.envs.tasks.plug import SEAT_XY
    n = 0
    for seed in range(100, 104):
        env.reset(seed=seed)
        expert = make_expert(env)
        expert.reset(seed)
        if misaim:
            expert.misaim((0.0, 0.006), 0.0, 15)
        for _ in range(env.task.max_steps):
            _, term, trunc, _ = env.advance(expert.act())
            depth, xy, _, _ = env.task.alignment(env.sim)
            n += depth > -0.002 and xy > SEAT_XY
            if term or trunc:
                break
    return n


def test_a_misaimed_expert_jams_the_prong_on_the_rim_where_the_clean_one_never_does(state_env):
    """PickPlaceExpert.misaim: the frames of a learning policy's jams for the encoder's corpus (notebook §23)."""
    env = state_env("plug-charger")
    assert _low_off_axis_steps(env, misaim=False) == 0
    assert _low_off_axis_steps(env, misaim=True) >= 8


def test_the_corpus_misaims_the_share_of_episodes_it_is_asked_to():
    from dataclasses import replace

    from rapolicy_ray.envs import make_env
    from rapolicy_ray.policy.config import PretrainConfig
    from rapolicy_ray.workflows.pretrain import misaim

    env = make_env("plug-charger", render=False)
    expert = make_expert(env)
    aimed = []
    for share in (0.0, 0.5, 1.0):
        cfg = replace(PretrainConfig(), misaim_share=share)
        n = 0
        for seed in range(200):
            expert.reset(seed)
            misaim(expert, cfg, seed)
            n += expert._aim_steps == cfg.misaim_steps
            if expert._aim_steps:
                assert cfg.misaim_xy[0] - 1e-9 <= np.linalg.norm(expert._aim[0]) <= cfg.misaim_xy[1] + 1e-9
                assert abs(expert._aim[1]) <= cfg.misaim_yaw
        aimed.append(n)
    env.close()
    assert aimed[0] == 0 and aimed[2] == 200 and 70 <= aimed[1] <= 130
    with pytest.raises(ValueError, match="misaim_share"):
        PretrainConfig(misaim_share=1.5)
