"""Per-decision policy cost on this CPU, batch 1: encoder (both cameras) and actor at K flow steps.

    python benchmarks/policy_speed.py [--repeats 300] [--threads 1]

The default preset's networks (weights do not change the cost). Rollout runs
in a Ray actor with one CPU, where torch is single-threaded: --threads 1 is
that case.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402
import torch  # noqa: E402

from rapolicy_ray.envs import TASKS  # noqa: E402
from rapolicy_ray.policy.config import preset  # noqa: E402
from rapolicy_ray.policy.encoder import VisionLanguageEncoder, freeze  # noqa: E402
from rapolicy_ray.policy.language import PromptBank, token_embeddings  # noqa: E402
from rapolicy_ray.policy.policy import Policy  # noqa: E402


def timed(fn, repeats: int) -> float:
    for _ in range(10):
        fn()
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats * 1000


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=300)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--preset", default="default")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    cfg = preset(args.preset).policy
    prompt = "plug the charger into the socket"
    enc = freeze(VisionLanguageEncoder(cfg.encoder, PromptBank(token_embeddings([prompt]))))
    policy = Policy.build("plug-charger", 5, cfg, encoder=enc, state_dim=TASKS["plug-charger"].state_dim)
    s = cfg.encoder.image_size
    rng = np.random.default_rng(0)
    obs = {"wrist_rgb": rng.integers(0, 255, (s, s, 3), dtype=np.uint8),
           "scene_rgb": rng.integers(0, 255, (s, s, 3), dtype=np.uint8),
           "instruction": prompt, "proprio": np.zeros(11, np.float32)}
    feats = policy.encode([obs])
    prop = obs["proprio"][None]
    z = rng.standard_normal((1, 5, 5)).astype(np.float32)
    enc_ms = timed(lambda: policy.encode([obs]), args.repeats)
    print(f"torch threads {args.threads}, preset {args.preset}: encoder {sum(p.numel() for p in enc.parameters()):,} "
          f"params, actor {sum(p.numel() for p in policy.actor.parameters()):,} params")
    print(f"encoder, both {s}px cameras + instruction: {enc_ms:6.2f} ms")
    if policy.encoder is not enc:  # the state read-out (notebook §21) on top: a ridge of the features
        base_ms = timed(lambda: enc.encode([obs]), args.repeats)
        print(f"  of which the state read-out: {enc_ms - base_ms:6.2f} ms (the CNNs alone {base_ms:6.2f} ms)")
    one = None
    for k in (1, 2, 3, 10):
        ms = timed(lambda: policy.sample(feats, prop, z, steps=k), args.repeats)
        one = one or ms
        print(f"actor, {k:>2} flow step(s):                  {ms:6.2f} ms  ({ms / one:4.1f}x one step)")
    import dataclasses

    shared = freeze(VisionLanguageEncoder(dataclasses.replace(cfg.encoder, separate_cameras=not
                                                              cfg.encoder.separate_cameras), enc.prompts))
    ms = timed(lambda: shared.encode([obs]), args.repeats)
    label = "shared" if cfg.encoder.separate_cameras else "separate"
    print(f"encoder with {label} camera CNNs instead: {ms:6.2f} ms "
          f"({sum(p.numel() for p in shared.parameters()):,} params)")
    # The encoder before issue 13 (keypoints off a 6 x 6 map), timed in the same process: the cost of the finer map.
    before = freeze(VisionLanguageEncoder(dataclasses.replace(cfg.encoder, channels=(16, 32, 64, 64), strides=None),
                                          enc.prompts))
    ms_before = timed(lambda: before.encode([obs]), args.repeats)
    enc_ms = timed(lambda: policy.encode([obs]), args.repeats)  # again, beside it
    print(f"encoder before issue 13 (stride-2 only, 6 x 6 keypoint map): {ms_before:6.2f} ms; "
          f"this one {enc_ms:6.2f} ms ({enc_ms / ms_before:.2f}x)")


if __name__ == "__main__":
    main()
