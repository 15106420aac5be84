"""Success predicates: states that pass, and states that nearly pass."""

import math

import numpy as np
import pytest

from rapolicy_ray.envs.tasks import plug, stack, wipe
from rapolicy_ray.envs.tasks.five import LEMON

OPEN_STILL = np.array([0, 0, 0, 0, -1.0])


def park_hand(env):
    """Hand high above the table, fingers open, so nothing touches the objects."""
    env.sim.set_hand([-0.25, 0.0, 0.3], 0.0, opening=0.09)
    env.sim.set_gripper_target(0.09)
    env._target = env.sim.tcp
    env.sim.forward()


def settle(env, steps=6):
    info = {}
    for _ in range(steps):
        _, _, term, _, info = env.step(OPEN_STILL)
        if term:
            break
    return info


def seat_charger(env, dz=0.0, dxy=(0.0, 0.0), dyaw=0.0):
    sim = env.sim
    sock, yaw = sim.pos("socket"), sim.yaw("socket")
    sim.set_free_pose("charger", sock + [dxy[0], dxy[1], plug.TIP_BELOW + 0.001 + dz], yaw=yaw + dyaw)
    sim.forward()
    return env.task.evaluate(sim)


def test_plug_seated_passes_and_near_misses_fail(state_env):
    env = state_env("plug-charger")
    env.reset(seed=5)
    park_hand(env)
    assert seat_charger(env).success
    assert seat_charger(env, dyaw=math.pi).success  # the prong is symmetric under a half turn
    assert not seat_charger(env, dz=0.01).success, "1 cm out is not seated"
    assert not seat_charger(env, dxy=(0.005, 0.0)).success, "5 mm off the hole's axis"
    assert not seat_charger(env, dyaw=math.radians(20)).success, "turned 20 degrees"


def test_plug_physics_blocks_a_misaligned_prong(state_env):
    env = state_env("plug-charger")
    env.reset(seed=5)
    park_hand(env)
    seat_charger(env, dz=0.03, dyaw=math.radians(90))  # crossways above the hole
    info = settle(env, 8)
    depth = info["insert_depth"]
    assert not info["success"] and depth < 0.002, f"crossways prong went {depth * 1000:.1f} mm into the hole"


def place_stack(env, offset=(0.0, 0.0), dyaw=0.0, height=stack.BLOCK, top="yellow_block", bottom="green_block"):
    sim = env.sim
    g = sim.pos(bottom)
    sim.set_free_pose(top, g + [offset[0], offset[1], height + 0.001], yaw=sim.yaw(bottom) + dyaw)
    sim.forward()


def test_stack_needs_on_top_aligned_released_and_still(state_env):
    env = state_env("stack-blocks")
    env.reset(seed=2)
    park_hand(env)
    place_stack(env)
    first = env.task.evaluate(env.sim)
    assert not first.success, "success needs the stack still for a moment, not one frame"
    assert settle(env)["success"]

    for offset, dyaw, why in [((0.045, 0.0), 0.0, "beside"), ((0.0, 0.0), math.radians(40), "turned 40 deg")]:
        env.reset(seed=2)
        park_hand(env)
        if why == "beside":
            place_stack(env, offset=offset, height=0.0)
        else:
            place_stack(env, dyaw=dyaw)
        assert not settle(env)["success"], why


def test_wipe_needs_ninety_percent(state_env):
    env = state_env("wipe-whiteboard")
    env.reset(seed=4)
    n = wipe.N_MARKS
    for k, ok in [(int(0.85 * n), False), (math.ceil(0.9 * n) - 1, False), (math.ceil(0.9 * n), True)]:
        erased = np.zeros(n, bool)
        erased[:k] = True
        env.task.set_erased(env.sim, erased)
        assert env.task.evaluate(env.sim).success is ok, f"{k}/{n} erased"
        # What the cameras see follows what is erased.
        assert env.task.painted_marks() == n - k


def test_marks_vanish_only_under_a_held_eraser_touching_the_board(state_env):
    env = state_env("wipe-whiteboard")
    env.reset(seed=4)
    park_hand(env)
    # Lying on the writing, not held: nothing is erased.
    sim, task = env.sim, env.task
    target = task.marks_xy[0]
    sim.set_free_pose("eraser", [target[0], target[1], wipe.BOARD_TOP + wipe.ERASER[2] + 0.001])
    sim.forward()
    settle(env, 5)
    assert task.under_eraser(sim).any() and not task.erased.any()

    # Held by the expert: lifted over the writing erases nothing; touching it erases what is beneath.
    from rapolicy_ray.experts import make_expert

    env.reset(seed=4)
    expert = make_expert(env, seed=0)
    expert.reset(seed=0)
    saw_hover = False
    for _ in range(env.max_steps):
        env.step(expert.act())
        if sim.grasped("eraser") and task.under_eraser(sim).any() and not task.wiping(sim):
            saw_hover = True
            assert not task.erased.any(), "marks vanished under a lifted eraser"
        if task.erased.any():
            break
    assert saw_hover and task.erased.any()
    assert task.wiping(sim) or task.erased_fraction > 0


def put_in_basket(env, obj, z):
    b = env.sim.pos("basket")
    env.sim.set_free_pose(obj, b + [0.0, 0.0, z])
    env.sim.forward()


def test_banana_in_basket_released_passes_outside_fails(state_env):
    env = state_env("pick-banana")
    env.reset(seed=1)
    park_hand(env)
    put_in_basket(env, "banana", 0.03)
    assert settle(env, 10)["success"]
    env.reset(seed=1)
    park_hand(env)
    b = env.sim.pos("basket")
    env.sim.set_free_pose("banana", b + [0.14, 0.0, 0.02])
    env.sim.forward()
    assert not settle(env, 10)["success"]


@pytest.mark.parametrize("prompt, obj, ok", [(0, "lemon", True), (1, "lemon", False), (2, "yellow_block", False)])
def test_five_task_scores_only_the_commanded_object(state_env, prompt, obj, ok):
    env = state_env("five-task")
    env.reset(seed=0, options={"prompt": prompt})
    park_hand(env)
    put_in_basket(env, obj, LEMON[2] + 0.01)
    info = settle(env, 10)
    assert info["success"] is ok
    assert info["failure"] is (not ok), info["failure_reason"]
    if not ok:
        assert "wrong placement" in info["failure_reason"]


def test_five_task_reverse_stack_fails(state_env):
    env = state_env("five-task")
    env.reset(seed=0, options={"prompt": 3})  # yellow on green
    park_hand(env)
    place_stack(env, top="green_block", bottom="yellow_block")
    info = settle(env)
    assert info["failure"] and not info["success"]
    env.reset(seed=0, options={"prompt": 4})  # green on yellow: the same state now succeeds
    park_hand(env)
    place_stack(env, top="green_block", bottom="yellow_block")
    assert settle(env)["success"]


def test_cameras_see_the_writing_vanish():
    from rapolicy_ray.envs import make_env

    env = make_env("wipe-whiteboard", image_size=128)
    try:
        obs, _ = env.reset(seed=4)

        def red(img):
            return int(((img[..., 0] > 150) & (img[..., 1] < 80) & (img[..., 2] < 80)).sum())

        before = red(obs["scene_rgb"])
        half = np.zeros(wipe.N_MARKS, bool)
        half[: wipe.N_MARKS // 2] = True
        env.task.set_erased(env.sim, half)
        mid = red(env.step(OPEN_STILL)[0]["scene_rgb"])
        env.task.set_erased(env.sim, np.ones(wipe.N_MARKS, bool))
        after = red(env.step(OPEN_STILL)[0]["scene_rgb"])
        assert before > 20 and 0.2 * before < mid < 0.8 * before and after == 0
    finally:
        env.close()
