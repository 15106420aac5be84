"""How often the simulated operator takes over: on the expert, on a noisy expert, on random actions.

    python benchmarks/operator_rates.py [--episodes 50]

Episode intervention rate (episodes with at least one take-over) and the
fraction of control steps the operator acted, default OperatorConfig.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402

from rapolicy_ray.envs import TASKS, make_env  # noqa: E402
from rapolicy_ray.envs.chunking import closed_loop, decisions  # noqa: E402
from rapolicy_ray.experts import make_expert  # noqa: E402
from rapolicy_ray.experts.operator import OperatorConfig, SimulatedOperator  # noqa: E402


def rates(task: str, mode: str, episodes: int):
    env = make_env(task, render=False)
    op = SimulatedOperator(env, OperatorConfig(), seed=0)
    expert = make_expert(env, noise=0.3 if mode == "noisy expert" else 0.0, seed=0)
    rng = np.random.default_rng(0)
    act = (lambda obs: rng.uniform(-1, 1, (env.task.chunk_len, 5))) if mode == "random" else closed_loop(expert.act)
    hit = succ = 0
    op_steps = steps = 0
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)
        op.reset(seed)
        any_op = False
        for r in decisions(env, obs, act, op):
            any_op |= bool(r.intervened.any())
            op_steps += int(r.intervened.sum())
            steps += r.n_steps
        hit += any_op
        succ += r.info["success"]
    return hit / episodes, op_steps / steps, succ / episodes


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=50)
    args = p.parse_args()
    print(f"{'task':<17} {'policy':<13} {'episodes w/ take-over':>22} {'operator steps':>15} {'success':>8}")
    for task in TASKS:
        for mode in ("expert", "noisy expert", "random"):
            ir, frac, sr = rates(task, mode, args.episodes)
            print(f"{task:<17} {mode:<13} {ir:>22.0%} {frac:>15.0%} {sr:>8.0%}", flush=True)


if __name__ == "__main__":
    main()
