"""Why pick-banana grasps do not hold (notebook §9.2): per control step, who let go and how.

    python benchmarks/learning/grasp_trace.py trace POLICY_DIR|expert [--trials 20]
    python benchmarks/learning/grasp_trace.py eval POLICY_DIR [--trials 50] [--deadband 0.5 | --hold-oracle]

``trace``: over the evaluation seeds and latents (no exploration noise, no operator), every grasp lost,
with the gripper command of the step before (<= 0: the policy opened; else it slipped), the banana's
height, the hand's speed and whether it was a chunk's first step. ``expert`` traces the scripted expert.
``eval``: success on the evaluation seeds with the gripper command passed through a deadband
(|command| < band keeps the gripper as it is), or an oracle that never lets a held banana go away
from the basket: what a perfect gripper decision alone would give.
"""
from __future__ import annotations

import argparse
import collections

import numpy as np

from rapolicy_ray.envs import EnvConfig, make_env
from rapolicy_ray.envs.chunking import execute_chunk
from rapolicy_ray.envs.tasks.banana import RADIUS
from rapolicy_ray.experts import make_expert
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.workflows.evaluate import EVAL_SEED

TASK = "pick-banana"
GRIPPER = 4


class Recorder:
    """Never takes over; records the state before each step (the operator hook sees every step)."""

    def __init__(self, env):
        self.env, self.rows, self.first = env, [], False

    def reset(self, seed=None):
        self.rows = []

    def begin_decision(self):
        self.first = True

    def act(self, a):
        sim = self.env.sim
        self.rows.append({"grasped": sim.grasped("banana"), "cmd": float(a[GRIPPER]), "z": float(sim.pos("banana")[2]),
                          "speed": float(np.linalg.norm(sim.tcp_vel[:3])), "dz": float(a[2]), "first": self.first})
        self.first = False
        return a, False


class Deadband:
    """The gripper keeps its state unless the command passes +-band (close / stay / open)."""

    def __init__(self, env, band: float):
        self.band, self.closed, self.blocked = band, False, 0

    def reset(self, seed=None):
        self.closed = False

    def begin_decision(self):
        pass

    def act(self, a):
        a = a.copy()
        if a[GRIPPER] > self.band:
            self.closed = True
        elif a[GRIPPER] < -self.band:
            self.closed = False
        a[GRIPPER] = 1.0 if self.closed else -1.0
        return a, False


class HoldOracle:
    """A held banana further than ``radius`` from the basket is never let go (not counted as an intervention)."""

    def __init__(self, env, radius: float = 0.05):
        self.env, self.radius, self.blocked = env, radius, 0

    def reset(self, seed=None):
        pass

    def begin_decision(self):
        pass

    def act(self, a):
        sim = self.env.sim
        far = np.linalg.norm(sim.pos("banana")[:2] - sim.pos("basket")[:2]) > self.radius
        if a[GRIPPER] <= 0 and far and sim.grasped("banana"):
            a = a.copy()
            a[GRIPPER] = 1.0
            self.blocked += 1
        return a, False


def episodes(policy, trials: int, hook_of):
    """(success, hook) per evaluation seed; ``policy`` None runs the scripted expert."""
    env = make_env(TASK, EnvConfig(render=False))
    expert = make_expert(env)
    hook = hook_of(env)
    for i in range(trials):
        seed = EVAL_SEED + i
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed)
        expert.reset(seed)
        hook.reset(seed)
        while True:
            if policy is None:
                r = execute_chunk(env, lambda k: expert.act(), hook, horizon=10)
            else:
                z = rng.standard_normal((policy.chunk_len, policy.action_dim)).astype(np.float32)
                r = execute_chunk(env, np.clip(policy.act(obs, z), -1, 1), hook)
            obs = r.obs
            if r.terminated or r.truncated:
                break
        yield bool(r.info["success"]), hook


def trace(policy, trials: int) -> None:
    counts, losses = collections.Counter(), []
    for success, rec in episodes(policy, trials, Recorder):
        rows = rec.rows
        counts["success"] += success
        counts["grasps"] += sum(b["grasped"] and not a["grasped"] for a, b in zip(rows, rows[1:]))
        for a, b in zip(rows, rows[1:]):
            if a["grasped"] and not b["grasped"]:
                kind = "opened" if a["cmd"] <= 0 else ("slipped aloft" if a["z"] > RADIUS + 0.01 else "slipped low")
                counts[kind] += 1
                counts[f"{kind}, at a chunk's first step"] += a["first"]
                losses.append(f"{kind}: command {a['cmd']:+.2f}, banana z {a['z']:.3f} m, hand {a['speed']:.2f} m/s, "
                              f"dz command {a['dz']:+.2f}{', first step of a chunk' if a['first'] else ''}")
    print(dict(counts))
    print("\n".join(losses))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("trace", "eval"))
    ap.add_argument("policy", help="a pick-banana policy directory, or 'expert' (trace)")
    ap.add_argument("--trials", type=int, default=None)
    ap.add_argument("--deadband", type=float, default=0.0)
    ap.add_argument("--hold-oracle", action="store_true")
    args = ap.parse_args()
    policy = None if args.policy == "expert" else Policy.load(args.policy, task=TASK)
    if args.mode == "trace":
        return trace(policy, args.trials or 20)
    hook_of = (HoldOracle if args.hold_oracle else (lambda env: Deadband(env, args.deadband)) if args.deadband
               else Recorder)
    wins, hook = 0, None
    for success, hook in episodes(policy, args.trials or 50, hook_of):
        wins += success
    print(f"{args.policy}: {wins}/{args.trials or 50}" + (f", {hook.blocked} releases blocked" if args.hold_oracle else ""))


if __name__ == "__main__":
    main()
