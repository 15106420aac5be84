"""What a run's demo buffer held, and how far its final actor drifted from the demonstrations (notebook §19.4).

For each run directory (offline_demos runs: the SFT start's demonstrations in the buffers from the start):
- the demonstrations' share of the demo buffer's rows after a quarter, half, three quarters and all of the
  episodes, as the take-overs fill it;
- the share of the steps of the take-over rows that the operator acted (the rest are the policy's own steps
  in the same chunk: before the take-over, or after the hand-back);
- the one-step chunk error (clip(F(s, z), -1, 1), what the robot executes, against the demonstrated chunk, fresh z)
  on the demonstrations' rows of the SFT start and of the run's final actor, per prompt. Clipped, because an actor
  may drive the gripper entry past +-1 (rapolicy's final ones reach +-3), which the robot executes as +-1;
- with --heldout DIR (`rapolicy demos` of other seeds): the same error on those demonstrations, every chunk start
  (as SFT cuts them), SFT -> final: whether the run fits the demonstrations it trains on at the cost of others.

    python benchmarks/learning/demo_drift.py runs/results/table2/five-rapolicy-person-s0/run [RUN ...] [--heldout DIR]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from rapolicy_ray.data.demos import read_demos
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.workflows.sft import demo_dataset


def rows_of(run: Path) -> dict[str, np.ndarray]:
    store = ReplayBuffer.recover(run / "replay").store
    return store.take(np.arange(store.base, store.end))


def demo_share(rows: dict[str, np.ndarray]) -> list[float]:
    """The demonstrations' share of the (demonstration + take-over) rows at 1/4, 1/2, 3/4 and all episodes."""
    offline = rows["policy_version"] < 0
    takeover = rows["intervened"].any(1) & ~offline
    episodes = np.unique(rows["episode_id"])
    out = []
    for q in (0.25, 0.5, 0.75, 1.0):
        seen = rows["episode_id"] <= episodes[int(q * (len(episodes) - 1))]
        out.append(float(offline[seen].sum() / max(1, offline[seen].sum() + takeover[seen].sum())))
    return out


def clipped_error(policy: Policy, features: np.ndarray, proprio: np.ndarray, chunks: np.ndarray,
                  seed: int = 0) -> float:
    """Mean squared error of clip(F(s, z), -1, 1), one Euler step from fresh z, against the demonstrated chunks."""
    z = np.random.default_rng(seed).standard_normal(chunks.shape).astype(np.float32)
    pred = np.clip(policy.sample(features.astype(np.float32), proprio, z, steps=1), -1, 1)
    return float(((pred - chunks) ** 2).mean())


def heldout_error(policy: Policy, demos) -> float:
    """The clipped error on demonstrations the run never saw (every chunk start, as SFT cuts them)."""
    data = demo_dataset(demos, policy)
    return clipped_error(policy, data.features, data.proprio, data.actions)


def report(run: Path, heldout=None) -> dict:
    rows = rows_of(run)
    offline = rows["policy_version"] < 0
    takeover = rows["intervened"].any(1) & ~offline
    sft = Policy.load(json.loads((run / "run.json").read_text())["sft_checkpoint"])
    final = Policy.load(run / "final_policy")
    prompts = sorted(int(p) for p in np.unique(rows["task_id"][offline]))
    masks = [offline & (rows["task_id"] == k) for k in prompts]
    err = {name: [clipped_error(p, rows["features"][m], rows["proprio"][m], rows["actions"][m]) for m in masks]
           for name, p in (("sft", sft), ("final_actor", final))}
    if heldout is not None:
        err["heldout"] = [heldout_error(p, heldout) for p in (sft, final)]
    operator_steps = float(rows["intervened"][takeover].mean()) if takeover.any() else None  # None: no take-over
    summary = json.loads((run / "summary.json").read_text())
    periodic = [e["successes"] / e["trials"] for e in summary["periodic_eval"]]
    return {"run": str(run), "demo_share": demo_share(rows), "operator_steps": operator_steps,
            "final": summary["final_success"], "periodic_first": periodic[0],
            "periodic_last3": float(np.mean(periodic[-3:])),
            "takeover_rows": int(takeover.sum()), "demo_rows": int(offline.sum()), "prompts": prompts, **err}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--heldout", type=Path, default=None, help="a demo directory of other seeds")
    args = ap.parse_args()
    heldout = read_demos(args.heldout) if args.heldout else None
    print("| run | final | periodic eval: first / mean of the last three | demos' share of the demo buffer (1/4, 1/2, "
          "3/4, all episodes) | take-over rows | operator's steps in them | chunk error on its demos, SFT -> final "
          "(mean of the prompts; range of the final) | held out, SFT -> final |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for run in args.runs:
        r = report(run, heldout)
        fin = r["final_actor"]
        err = f"{np.mean(r['sft']):.4f} -> {np.mean(fin):.4f} ({min(fin):.4f}-{max(fin):.4f})"
        held = " -> ".join(f"{e:.4f}" for e in r["heldout"]) if "heldout" in r else ""
        print(f"| {run.parent.name} | {r['final'][0]}/{r['final'][1]} | {r['periodic_first']:.0%} / "
              f"{r['periodic_last3']:.0%} | {' / '.join(f'{s:.2f}' for s in r['demo_share'])} | {r['takeover_rows']} "
              f"| {'—' if r['operator_steps'] is None else format(r['operator_steps'], '.2f')} | {err} | {held} |",
              flush=True)


if __name__ == "__main__":
    main()
