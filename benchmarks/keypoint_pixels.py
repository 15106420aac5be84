"""Where a pretrained encoder's keypoint head puts each body, against where the cameras see it, on held-out frames.

Per task, per keypoint body and camera: the median and 90th-percentile pixel error of the body's channel
(``workflows/pretrain.py`` ``KEYPOINT_CHANNELS``) on the frames where the body is in view, at the cameras' image
resolution. The frames are the probes' (``encoder_error.py``: seeds 300,000+, unseen by the encoder).

    python benchmarks/keypoint_pixels.py ENCODER_DIR [--episodes 15]
"""
from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import torch

from encoder_error import PROBE_FRAMES, QUANTITIES, TEST_SEED
from rapolicy_ray.envs import TASKS
from rapolicy_ray.workflows.pretrain import gather_corpus, keypoint_offsets, load_pretrained_encoder


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("encoder")
    ap.add_argument("--episodes", type=int, default=15)
    args = ap.parse_args()
    encoder = load_pretrained_encoder(args.encoder)
    frames = replace(PROBE_FRAMES, keypoint_weight=1.0, episodes_per_task=args.episodes, seed=TEST_SEED)
    print("| task | body | camera | median (px) | 90th percentile (px) | frames in view |\n| --- | --- | --- | --- | --- | --- |")
    for i, task in enumerate(QUANTITIES):
        c = gather_corpus(task, frames, encoder.config.image_size, i)
        with torch.no_grad():
            _, points = encoder.forward_with_keypoints(torch.from_numpy(c.wrist), torch.from_numpy(c.scene),
                                                       encoder.prompts.index(c.instructions))
            offsets = keypoint_offsets(points, c, np.arange(len(c.targets)), encoder.config)
        for camera, (offset, seen) in offsets.items():
            err, seen = offset.norm(dim=-1).numpy(), seen.numpy()
            for j, body in enumerate(TASKS[task].keypoint_bodies):
                e = err[seen[:, j], j]
                if len(e):
                    print(f"| {task} | {body} | {camera} | {np.median(e):.2f} | {np.percentile(e, 90):.2f} | {len(e)} |",
                          flush=True)


if __name__ == "__main__":
    main()
