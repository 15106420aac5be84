"""The cost of one update group of each method, measured side by side (issue 17: the paper's point that
methods which predict the next action cost several times more per group).

    python benchmarks/group_cost.py [--rounds 5] [--task plug-charger] [--preset state] [--variants a,b,...]
                                    [--device cuda] [--actor-hidden 5120]

Each method's real ``Learner`` at the sizes of a training preset (``state``: the privileged state and a
256-wide actor; ``default``: the vision features and the 512-wide, 3-block actor of the VLA) (the actor of the policy it trains: the flow
actor, or HIL-SERL's Gaussian; the preset's critic, or ALOE's five heads), fed synthetic batches with every
column the replay hands out, one group at a time in turn (round-robin, so that the machine's noise falls on
all alike). Printed: the median wall seconds per group, the robot seconds a group stands for (SPEC §8: 2
robot s at the preset's pace; the same for every method), and the ratio to rapolicy from the same run.
Single process, one torch thread: the learner's own cost, not Ray's. ``--device cuda`` times the same groups on a
GPU (what a ``--use-gpu`` train worker runs; benchmarks/gpu_smoke.sh), ``--actor-hidden`` widens the actor (5120:
about 100M parameters, a VLA's action expert); the ``publish copy`` column is ``actor_numpy_state()``, the host
copy of the actor the learner hands to the weight store after each group (float32: views on the CPU, no copy), and
in bfloat16 (``publish_dtype``: rounded where the learner runs, then copied).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

DEFAULT = "rapolicy,flow-matching-actor,hg-dagger,predicted-action-target,aloe,hil-serl,expo-ft"


def batches(rng, n: int, batch: int, f: int, p: int, h: int, a: int) -> dict[str, np.ndarray]:
    """(n, batch, ...) synthetic replay batches, half of each batch demo rows."""
    shape = (n, batch)
    is_demo = np.zeros(shape, bool)
    is_demo[:, : batch // 2] = True
    f32 = np.float32
    return {"features": rng.standard_normal((*shape, f)).astype(np.float16),
            "proprio": rng.standard_normal((*shape, p)).astype(f32),
            "actions": rng.uniform(-1, 1, (*shape, h, a)).astype(f32),
            "latents": rng.standard_normal((*shape, h, a)).astype(f32),
            "chunk_return": np.where(rng.random(shape) < 0.1, 10.0, 0.0).astype(f32),
            "done": rng.random(shape) < 0.1,
            "next_features": rng.standard_normal((*shape, f)).astype(np.float16),
            "next_proprio": rng.standard_normal((*shape, p)).astype(f32),
            "intervened": is_demo[..., None] & (rng.random((*shape, h)) < 0.5),
            "is_demo": is_demo, "success": rng.random(shape) < 0.3,
            "step": rng.integers(0, 100, shape).astype(np.int32), "length": np.full(shape, 120, np.int32)}


def learner_of(variant: str, task: str, preset: str, device: str = "cpu", actor_hidden: int | None = None):
    """The variant's Learner at the training preset's sizes (the actor ``actor_hidden`` wide if given) on
    ``device``, past its critic warm-up."""
    import dataclasses

    import torch

    from rapolicy_ray.config.builder import Builder
    from rapolicy_ray.config.train_config import train_preset
    from rapolicy_ray.config.variants import apply_variant
    from rapolicy_ray.envs import PROPRIO_DIM, TASKS
    from rapolicy_ray.experiment.start import wrapped_config
    from rapolicy_ray.policy.policy import Policy

    cfg = apply_variant(train_preset(preset).replace(task=task), variant)
    probe = TASKS[task]()
    config = cfg.start_preset().policy
    if cfg.start_actor is not None and cfg.start_actor.wraps_flow_base:  # expo-ft: edit and selector around it
        config = wrapped_config(cfg, config)
    if actor_hidden is not None:
        config = dataclasses.replace(config, actor=dataclasses.replace(config.actor, hidden=actor_hidden))
    policy = Policy.build(task, probe.chunk_len, config, state_dim=probe.state_dim)
    torch.manual_seed(0)
    learner = Builder(cfg).learner(policy, device=device)
    learner.critic_steps = cfg.learner.critic_warmup  # time the steady state: critic and actor steps
    dims = (policy.feature_dim, PROPRIO_DIM, policy.chunk_len, policy.action_dim)
    return cfg, learner, dims


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5, help="timed groups per method (after one untimed)")
    ap.add_argument("--task", default="plug-charger")
    ap.add_argument("--preset", default="state", help="training preset whose network sizes are timed")
    ap.add_argument("--variants", default=DEFAULT)
    ap.add_argument("--device", default="cpu", help="where the learner runs: cpu, or cuda (a --use-gpu worker's)")
    ap.add_argument("--actor-hidden", type=int, default=None, help="the actor's width (the preset's if not given)")
    args = ap.parse_args()
    import torch

    def clock() -> float:  # a GPU runs ahead of Python: wait for its queue before reading the time
        if args.device.startswith("cuda"):
            torch.cuda.synchronize()
        return time.perf_counter()

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    names = args.variants.split(",")
    setups = {v: learner_of(v, args.task, args.preset, args.device, args.actor_hidden) for v in names}
    data = {}
    for v, (cfg, learner, dims) in setups.items():
        n = cfg.learner.critic_updates + cfg.learner.actor_updates
        data[v] = batches(rng, n, cfg.learner.batch_size, *dims)
        learner.update_group(data[v])  # untimed: allocations, first-call costs
    times, copies = {v: [] for v in names}, {v: [] for v in names}
    for r in range(args.rounds):
        for v in names:
            t0 = clock()
            setups[v][1].update_group(data[v])
            t1 = clock()
            setups[v][1].actor_numpy_state()
            t2 = clock()
            setups[v][1].actor_numpy_state("bfloat16")
            times[v].append(t1 - t0)
            copies[v].append((t2 - t1, clock() - t2))
        print(f"round {r + 1}/{args.rounds}: " + ", ".join(f"{v} {times[v][-1]:.2f} s" for v in names), flush=True)
    base = float(np.median(times[names[0]]))
    actor = sum(p.numel() for p in setups[names[0]][1].actor.parameters())
    print(f"\n{args.task}, {args.preset} preset, {actor / 1e6:.1f}M actor parameters, on {args.device}, one torch "
          f"thread, median of {args.rounds} groups:\n")
    print(f"| method | critic steps x batch | actor steps | chunk | s per group | x {names[0]} | publish copy s (float32, bfloat16) |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for v in names:
        cfg, _, dims = setups[v]
        med = float(np.median(times[v]))
        print(f"| {v} | {cfg.learner.critic_updates if cfg.learner.trains_critic else 0} x {cfg.learner.batch_size} "
              f"| {cfg.learner.actor_updates} | {dims[2]} | {med:.3f} | {med / base:.2f} | {np.median([c[0] for c in copies[v]]):.3f}, "
              f"{np.median([c[1] for c in copies[v]]):.3f} |")


if __name__ == "__main__":
    main()
