"""Where pick-banana policies fail: over the evaluation seeds (no exploration noise, no operator), how often
the banana is grasped at all, how long it stays held, and the furthest stage the expert's progress reaches.

    python benchmarks/learning/grasp_probe.py POLICY_DIR [POLICY_DIR ...] [--trials 20]
"""
from __future__ import annotations

import argparse
import collections

import numpy as np

from rapolicy_ray.envs import EnvConfig, make_env
from rapolicy_ray.envs.chunking import execute_chunk
from rapolicy_ray.experts import make_expert
from rapolicy_ray.workflows.evaluate import EVAL_SEED
from rapolicy_ray.policy.policy import Policy

TASK = "pick-banana"
STAGES = {0: "reaching", 3: "carrying", 7: "placed"}


def probe(policy: Policy, trials: int) -> dict:
    env = make_env(TASK, EnvConfig(render=False))
    expert = make_expert(env)
    out = collections.Counter()
    for i in range(trials):
        seed = EVAL_SEED + i  # the evaluation's own seeds and latents (policy.evaluate)
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)
        best, held = 0.0, 0
        while True:
            z = rng.standard_normal((policy.chunk_len, policy.action_dim)).astype(np.float32)
            r = execute_chunk(env, np.clip(policy.act(obs, z), -1, 1))
            obs = r.obs
            best = max(best, expert.observed_progress())
            held += env.sim.grasped(expert.obj)
            if r.terminated or r.truncated:
                break
        out["success"] += bool(r.info["success"])
        out["grasped at all"] += held > 0
        out["decisions held"] += held
        out[f"furthest: {STAGES.get(int(best), int(best))}"] += 1
    return dict(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policies", nargs="+")
    ap.add_argument("--trials", type=int, default=20)
    args = ap.parse_args()
    for path in args.policies:
        print(path, probe(Policy.load(path, task=TASK), args.trials), flush=True)


if __name__ == "__main__":
    main()
