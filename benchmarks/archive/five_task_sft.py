"""Issue 15: the five-task SFT start (one policy, five prompts, 30 demos each) against the actor's size and steps.

    python benchmarks/five_task_sft.py --demo-dir runs/i15/sft-five-state/demos --steps 6000 --hidden 256 --blocks 2 \
        [--preset state-rel]

The state preset (privileged state with the prompt's one-hot, no encoder to blame) with the actor and SFT steps
given; the same demos (record them once with `rapolicy sft --task five-task --preset state --demos 30`); 10 unseen
trials per prompt. Prints the one-step chunk MSE and the success per prompt, and writes them to OUT/sft.json.
"""

from __future__ import annotations

import argparse
import dataclasses

from rapolicy_ray.policy.config import preset
from rapolicy_ray.workflows.workflow import run_sft


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--demo-dir", required=True, help="recorded five-task demos (30 per prompt)")
    p.add_argument("--steps", type=int, default=1500, help="SFT gradient steps (the state preset: 1500)")
    p.add_argument("--hidden", type=int, default=256, help="actor width (the state preset: 256)")
    p.add_argument("--blocks", type=int, default=2, help="actor residual blocks (the state preset: 2)")
    p.add_argument("--lr", type=float, default=None, help="SFT learning rate (default: the preset's)")
    p.add_argument("--trials", type=int, default=10, help="trials per prompt")
    p.add_argument("--seed", type=int, default=0, help="SFT seed (the actor's initialisation and batches)")
    p.add_argument("--preset", default="state", choices=("state", "state-rel"),
                   help="state, or state-rel: the state with its goal-relative geometry (notebook §16)")
    p.add_argument("--out", default=None, help="run directory (default runs/i15/five-sft-<steps>-<hidden>x<blocks>)")
    a = p.parse_args()
    base = preset(a.preset)
    actor = dataclasses.replace(base.policy.actor, hidden=a.hidden, blocks=a.blocks)
    sft = dataclasses.replace(base.sft, steps=a.steps, seed=a.seed, **({"lr": a.lr} if a.lr is not None else {}))
    chosen = dataclasses.replace(base, policy=dataclasses.replace(base.policy, actor=actor), sft=sft)
    out = a.out or f"runs/i15/five-sft-{a.preset}-{a.steps}-{a.hidden}x{a.blocks}-s{a.seed}"
    _, result = run_sft("five-task", chosen, out, demo_dir=a.demo_dir, trials=a.trials, progress=False)
    print(f"preset {a.preset}, steps {a.steps}, actor {a.hidden}x{a.blocks}:")
    print(result.table())


if __name__ == "__main__":
    main()
