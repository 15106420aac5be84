"""The frozen read-out's error on the frames a policy itself visits, not the expert's (notebook §23).

    python benchmarks/learning/readout_on_policy.py POLICY_DIR [POLICY_DIR ...] [--trials 50]

benchmarks/encoder_error.py scores a read-out on held-out expert episodes; a learner acts on the frames its own
policy brings about (a plug pressed against the rim, a hand off the expert's path). Over the evaluation seeds (as
`rapolicy eval`, one torch thread), at every decision the read-out's state from the frozen features is set against
the sim's privileged state. Printed per policy, over the successful and the failed episodes apart: the median and
90th percentile of each quantity (mm, deg), the object-to-goal error near the goal (under 30 mm), and how much of
that error is one offset an episode keeps (the norm of its mean error near the goal) rather than frame-to-frame
jitter (the spread about that mean): an offset held through an insertion is what a learner cannot average away.
``--oracle`` lets the policy act on the sim's true state in place of its read-out's: how many successes a perfect
read-out would give the same actor.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch

from rapolicy_ray.envs import make_env
from rapolicy_ray.envs.chunking import play_episode
from rapolicy_ray.envs.sim import tilt_of_quat
from rapolicy_ray.policy.policy import Policy, evaluation_latent
from rapolicy_ray.policy.readout import ReadoutEncoder
from rapolicy_ray.policy.state_features import state_features
from rapolicy_ray.workflows.evaluate import EVAL_SEED, env_config, one_thread

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from encoder_error import NEAR_MM, QUANTITIES, errors  # noqa: E402  (the held-out probe's quantities)


class TrueState(torch.nn.Module):
    """In a policy's encoder in place of its ``readout``: the state features of the true state, the encoder's own
    features unchanged (what a perfect read-out would give the same actor): from the sim at each decision once
    ``env`` is bound, else from ``rows`` (a demo table's states, while its frames are encoded)."""

    def __init__(self, readout, env=None):
        super().__init__()
        self.readout, self.task, self.scale, self.env = readout, readout.task, readout.scale, env
        self.rows: np.ndarray | None = None

    def features(self, features: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        if self.env is not None:
            state = self.env.task.privileged_state(self.env.sim).astype(np.float32)[None]
        elif self.rows is not None and len(self.rows) == len(features):
            state = self.rows
        else:
            raise RuntimeError("TrueState needs a bound env or the demo states (rows) of the frames it encodes")
        return state_features(self.task, self.scale, state, proprio)


def episode_frames(policy: Policy, trials: int, oracle: bool = False, first_seed: int = EVAL_SEED) -> list[dict]:
    """Per evaluation episode (reset seeds from ``first_seed``): the read-out's and the true state at each decision,
    and the episode's success (``oracle``: the policy acts on the true state in place of its read-out's)."""
    encoder: ReadoutEncoder = policy.encoder
    env = make_env(policy.task, env_config(policy))
    readout = encoder.readout
    if oracle:
        encoder.readout = TrueState(readout, env)
    out = []
    for i in range(trials):
        seed = first_seed + i
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed)
        pred, true, tilt, x = [], [], [], []

        def act(o):
            proprio = np.asarray(o["proprio"], np.float32)[None]
            feats = encoder.base.encode([o])
            x.append(np.concatenate([feats, proprio], axis=1)[0])
            pred.append(readout.state(feats, proprio)[0])
            true.append(env.task.privileged_state(env.sim).astype(np.float32))
            tilt.append(math.degrees(tilt_of_quat(env.sim.quat(env.task.objects[0]))))
            return policy.act(o, evaluation_latent(policy, rng))

        r = play_episode(env, obs, act)
        out.append({"pred": np.array(pred), "true": np.array(true), "tilt": np.array(tilt), "x": np.array(x),
                    "success": bool(r.info["success"])})
    env.close()
    encoder.readout = readout
    return out


def goal_offsets(task: str, episodes: list[dict]) -> tuple[list[float], list[float], list[float], list[float]]:
    """Per episode with frames near the goal: the norm of its mean object-to-goal error there (mm), the spread of
    the error about that mean (mm, root mean square), the error at its first decision there (before any contact
    the policy makes there) and the share of its decisions there with the object tilted over 5 deg."""
    name = next(n for n in QUANTITIES[task](episodes[0]["true"]) if " to " in n)
    offsets, jitters, first, tilted = [], [], [], []
    for e in episodes:
        p, t = QUANTITIES[task](e["pred"])[name], QUANTITIES[task](e["true"])[name]
        near = 1000 * np.linalg.norm(t[:, :2], axis=1) < NEAR_MM
        if near.sum() < 2:
            continue
        err = 1000 * (p[near] - t[near])[:, :2]
        offsets.append(float(np.linalg.norm(err.mean(0))))
        jitters.append(float(np.sqrt(((err - err.mean(0)) ** 2).sum(1).mean())))
        first.append(float(np.linalg.norm(err[0])))
        tilted.append(float((e["tilt"][near] > 5).mean()))
    return offsets, jitters, first, tilted


def median(v: np.ndarray) -> float:
    return float(np.median(v)) if len(v) else float("nan")


def report(policy_dir: str, task: str, episodes: list[dict]) -> None:
    wins = sum(e["success"] for e in episodes)
    print(f"\n{policy_dir}: {wins}/{len(episodes)} successes")
    print("| episodes | decisions | " + " | ".join(QUANTITIES[task](episodes[0]["true"])) + " | near-goal offset an "
          "episode keeps (median) | near-goal jitter (median) | first near-goal decision (median) | near-goal "
          "decisions tilted > 5 deg |")
    for label, group in (("all", episodes), ("successes", [e for e in episodes if e["success"]]),
                         ("failures", [e for e in episodes if not e["success"]])):
        if not group:
            continue
        pred = np.concatenate([e["pred"] for e in group])
        true = np.concatenate([e["true"] for e in group])
        cells = []
        for q, (med, p90, near, n) in errors(task, pred, true).items():
            cells.append(f"{med:.1f} / {p90:.1f}" + (f" (near {near:.1f}, {n})" if near is not None else ""))
        off, jit, first, tilted = (np.array(v) for v in goal_offsets(task, group))
        print(f"| {label} ({len(group)}) | {len(pred)} | " + " | ".join(cells)
              + f" | {median(off):.1f} mm ({len(off)} eps) | {median(jit):.1f} mm | {median(first):.1f} mm | "
              + f"{100 * tilted.mean() if len(tilted) else float('nan'):.0f}% |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("policies", nargs="+", help="policy directories whose encoder carries a state read-out")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--seed", type=int, default=EVAL_SEED, help="first reset seed (default: the evaluation seeds; "
                    "others for frames to fit a read-out on, benchmarks/archive/readout_sweep.py --policy-frames)")
    ap.add_argument("--oracle", action="store_true", help="the policy acts on the sim's true state in place of its "
                    "read-out's (an upper bound on what a better read-out gives the same actor)")
    ap.add_argument("--save-frames", metavar="NPZ", help="keep the first policy's decisions ([features, proprio], "
                    "state, tilt, success, episode) for benchmarks/archive/readout_sweep.py --policy-frames")
    args = ap.parse_args()
    for k, d in enumerate(args.policies):
        policy = Policy.load(d)
        if not isinstance(policy.encoder, ReadoutEncoder):
            raise SystemExit(f"{d} carries no state read-out (PolicyConfig.state_readout is None): nothing to score")
        with one_thread():
            episodes = episode_frames(policy, args.trials, args.oracle, args.seed)
        report(d + (" acting on the true state in place of its read-out" if args.oracle else ""), policy.task,
               episodes)
        if args.save_frames and k == 0:
            save_frames(args.save_frames, episodes)


def save_frames(path: str, episodes: list[dict]) -> None:
    np.savez(path, x=np.concatenate([e["x"] for e in episodes]), y=np.concatenate([e["true"] for e in episodes]),
             tilt=np.concatenate([e["tilt"] for e in episodes]),
             success=np.concatenate([np.full(len(e["x"]), e["success"]) for e in episodes]),
             episode=np.concatenate([np.full(len(e["x"]), i) for i, e in enumerate(episodes)]))
    print(f"kept {sum(len(e['x']) for e in episodes)} decisions in {path}")


if __name__ == "__main__":
    main()
