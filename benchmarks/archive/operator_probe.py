"""One policy under each named operator: how often it succeeds with and without help, and how the operator acts.

    python benchmarks/learning/operator_probe.py TASK POLICY_DIR [--sigma 0.1] [--episodes 20] [--operators perfect person poor]

Episodes reset with seeds 10000.. (apart from demo and evaluation seeds); no learning, no Ray.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np

from rapolicy_ray.envs import EnvConfig, make_env
from rapolicy_ray.experts.operator import OPERATOR_PRESETS, SimulatedOperator
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.rollout.worker import RolloutConfig, RolloutWorker
from rapolicy_ray.core.stats import rate_text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("policy")
    ap.add_argument("--sigma", type=float, default=0.1)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--operators", nargs="+", default=["perfect", "person", "poor"])
    args = ap.parse_args()
    policy = Policy.load(args.policy, task=args.task)
    env = make_env(args.task, EnvConfig(render=False))
    for name in args.operators:
        op = SimulatedOperator(env, OPERATOR_PRESETS[name], seed=0)
        worker = RolloutWorker(env, policy, op, RolloutConfig(sigma=args.sigma), seed=0)
        stats = [worker.run_episode(10_000 + k)[1] for k in range(args.episodes)]
        n, reasons = len(stats), collections.Counter(r for s in stats for r in s.takeovers)
        helped = sum(s.success for s in stats)
        alone = sum(s.autonomous_success for s in stats)
        print(f"{name}: success {rate_text(helped, n)}, without take-over {rate_text(alone, n)}, "
              f"episodes with a take-over {sum(s.intervened for s in stats)}/{n}, "
              f"operator's share of steps {sum(s.operator_steps for s in stats) / sum(s.steps for s in stats):.2f}, "
              f"take-overs {sum(reasons.values()) / n:.2f}/episode {dict(reasons)}, "
              f"let pass {sum(s.let_pass for s in stats) / n:.2f}/episode, "
              f"mean length {np.mean([s.steps for s in stats]):.0f} steps", flush=True)


if __name__ == "__main__":
    main()
