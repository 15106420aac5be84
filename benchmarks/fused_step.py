"""The learner's optimiser and EMA steps, fused against per tensor, measured side by side (session 25).

    python benchmarks/fused_step.py [--rounds 30] [--preset state] [--task plug-charger]

Two real ``Learner``s of the preset, fed the same synthetic batches (``group_cost.batches``), one group each in
turn on one torch thread: the shipped one (fused Adam, one ``_foreach_lerp_`` for the EMA target over the kept
parameter lists) and the same learner with the per-tensor steps it had before (``torch.optim.Adam``'s default
loop on CPU, one ``lerp_`` per tensor over ``parameters()``). Printed: the median seconds per group of each and
their ratio. The figures are in docs/BENCHMARKS.md ("The cost of an update group").
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from group_cost import batches, learner_of  # noqa: E402


def per_tensor(learner) -> None:
    """Give ``learner`` the per-tensor steps: Adam's loop over tensors, and the EMA's."""
    import torch

    import rapolicy_ray.learner.learner as module

    cfg = learner.config
    learner.opt_critic = torch.optim.Adam(learner.critic.parameters(), lr=cfg.lr)
    learner.opt_actor = torch.optim.Adam(learner.actor.parameters(), lr=cfg.actor_lr or cfg.lr)

    def step(b):  # the critic step with the old EMA: a lerp_ per tensor, the module tree walked every step
        fused, module.ema_update = module.ema_update, lambda t, o, rate: [
            a.lerp_(c, rate) for a, c in zip(learner.target.parameters(), learner.critic.parameters())]
        try:
            return type(learner).critic_step(learner, b)
        finally:
            module.ema_update = fused

    learner.critic_step = step


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=30, help="timed groups of each (after one untimed)")
    ap.add_argument("--task", default="plug-charger")
    ap.add_argument("--preset", default="state", help="training preset whose network sizes are timed")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    cfg, fused, dims = learner_of("rapolicy", args.task, args.preset)
    _, old, _ = learner_of("rapolicy", args.task, args.preset)
    per_tensor(old)
    data = batches(np.random.default_rng(0), cfg.learner.critic_updates + cfg.learner.actor_updates,
                   cfg.learner.batch_size, *dims)
    times = {"per tensor": [], "fused": []}
    for r in range(args.rounds + 1):
        for name, learner in (("per tensor", old), ("fused", fused)):
            t0 = time.perf_counter()
            learner.update_group(data)
            if r:  # the first group of each is untimed: allocations, first-call costs
                times[name].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in times.items()}
    print(f"{args.task}, {args.preset} preset, one torch thread, median of {args.rounds} groups: per tensor "
          f"{med['per tensor']:.3f} s, fused {med['fused']:.3f} s, fused / per tensor {med['fused'] / med['per tensor']:.2f}")


if __name__ == "__main__":
    main()
