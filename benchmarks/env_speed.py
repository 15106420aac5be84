"""Control steps per second per task, state-only and with both cameras rendered every step.

    python benchmarks/env_speed.py [--steps 600] [--size 96]

Single process; the scripted expert drives (realistic contacts); resets are
included as they would be in rollout. Both modes run side by side per task.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from rapolicy_ray.envs import TASKS, EnvConfig, make_env  # noqa: E402
from rapolicy_ray.experts import make_expert  # noqa: E402


def steps_per_second(task: str, config: EnvConfig, steps: int) -> float:
    env = make_env(task, config)
    expert = make_expert(env, seed=0)
    seed = 0
    env.reset(seed=seed)
    expert.reset(seed)
    env.step(expert.act())  # the renderer's first frame builds its GL context: not timed
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(expert.act())
        if term or trunc:
            seed += 1
            env.reset(seed=seed)
            expert.reset(seed)
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=600)
    p.add_argument("--size", type=int, default=96)
    args = p.parse_args()
    print(f"control steps/s, single process, {os.cpu_count()} cores, cameras {args.size}px")
    print(f"{'task':<17} {'state-only':>11} {'2 cameras':>10} {'ratio':>6}")
    for task in TASKS:
        state = steps_per_second(task, EnvConfig(render=False), args.steps)
        pixels = steps_per_second(task, EnvConfig(image_size=args.size), args.steps)
        print(f"{task:<17} {state:>11.0f} {pixels:>10.0f} {state / pixels:>6.1f}", flush=True)


if __name__ == "__main__":
    main()
