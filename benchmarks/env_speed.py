"""Control steps per second per task, state-only and with both cameras rendered every step.

    python benchmarks/env_speed.py [--steps 600] [--size 96]

Single process; the scripted expert drives whole episodes (realistic contacts);
resets are included as they would be in rollout. All modes run side by side per
task; "per chunk" renders both cameras once per action chunk (H steps), as
rollout does.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from rapolicy_ray.envs import TASKS, EnvConfig, make_env  # noqa: E402
from rapolicy_ray.envs.chunking import closed_loop, play_episode  # noqa: E402
from rapolicy_ray.experts import make_expert  # noqa: E402


def steps_per_second(task: str, config: EnvConfig, steps: int, chunked: bool = False) -> float:
    """Expert-driven steps/s over whole episodes (reset seeds 0, 1, ...) until ``steps`` have run; ``chunked``
    runs H-step chunks that observe only their last step, as rollout does."""
    env = make_env(task, config)
    expert = make_expert(env, seed=0)
    env.reset(seed=0)
    expert.reset(0)
    env.step(expert.act())  # the renderer's first frame builds its GL context: not timed
    t0 = time.perf_counter()
    done = seed = 0
    while done < steps:
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)
        done += (play_episode(env, obs, closed_loop(expert.act)).info["step"] if chunked
                 else stepped_episode(env, expert))
        seed += 1
    dt = time.perf_counter() - t0
    env.close()
    return done / dt


def stepped_episode(env, expert) -> int:
    """One episode of ``env.step`` itself, every step observed (its cameras rendered): the baseline measured is the
    env's own step, so it is not run through play_episode, whose chunk bookkeeping would be timed with it."""
    while True:
        _, _, term, trunc, info = env.step(expert.act())
        if term or trunc:
            return info["step"]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--size", type=int, default=96)
    args = p.parse_args()
    print(f"control steps/s, single process, {os.cpu_count()} cores, cameras {args.size}px")
    print(f"{'task':<17} {'state-only':>11} {'2 cameras':>10} {'ratio':>6} {'2 cameras, per chunk':>21}")
    for task in TASKS:
        state = steps_per_second(task, EnvConfig(render=False), args.steps)
        pixels = steps_per_second(task, EnvConfig(image_size=args.size), args.steps)
        chunked = steps_per_second(task, EnvConfig(image_size=args.size), args.steps, chunked=True)
        print(f"{task:<17} {state:>11.0f} {pixels:>10.0f} {state / pixels:>6.1f} {chunked:>21.0f}", flush=True)


if __name__ == "__main__":
    main()
