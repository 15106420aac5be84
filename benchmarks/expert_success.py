"""Scripted-expert success over 100 seeded episodes per task, at a few noise levels.

    python benchmarks/expert_success.py [--episodes 100] [--noise 0,0.1,0.3]

State-only (no rendering): success does not depend on the cameras.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from rapolicy_ray.envs import TASKS, make_env  # noqa: E402
from rapolicy_ray.envs.chunking import closed_loop, play_episode  # noqa: E402
from rapolicy_ray.experts import make_expert  # noqa: E402


def run(task: str, episodes: int, noise: float, first_seed: int = 0):
    env = make_env(task, render=False)
    expert = make_expert(env, noise=noise, seed=first_seed)
    wins, steps = 0, 0
    for seed in range(first_seed, first_seed + episodes):
        obs, _ = env.reset(seed=seed)
        expert.reset(seed=seed)
        info = play_episode(env, obs, closed_loop(expert.act)).info
        wins += info["success"]
        steps += info["step"]
    return wins, steps / episodes


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--noise", default="0,0.1,0.3")
    args = p.parse_args()
    noises = [float(x) for x in args.noise.split(",")]
    print(f"{'task':<17}" + "".join(f"  noise {n:<4} success  mean steps" for n in noises))
    for task in TASKS:
        t0 = time.time()
        row = f"{task:<17}"
        for n in noises:
            wins, mean_len = run(task, args.episodes, n)
            row += f"  {wins:>3}/{args.episodes:<3}           {mean_len:6.1f}    "
        print(row + f"  ({time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
