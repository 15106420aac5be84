"""How many millimetres one camera pixel spans at plug-charger's socket while the charger is inserted.

    python benchmarks/pixel_scale.py [--episodes 15] [--image-size 96]

The expert's episodes at the held-out probe seeds (300,000+, as ``encoder_error.py``); on every frame with the
charger within 2 cm of the socket in xy (the insertion: the episodes are decided there), the socket's centre and
points 1 mm beside it along x and y are projected into both cameras (``envs/cameras.py``, the pinhole models
the keypoint head is trained against) at the encoder's image size. Printed per camera: the median millimetres per
pixel (and its 10-90% range), against the 2.5 mm clearance of the hole: what a frozen encoder must resolve below
one pixel. Session 25: the lead "a wrist view at a higher resolution" of the notebook section 24.4.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


def mm_per_pixel(episodes: int, image_size: int, first_seed: int = 300_000) -> dict[str, np.ndarray]:
    """Per camera, the millimetres a pixel spans at the socket on each insertion frame."""
    from rapolicy_ray.envs import make_env
    from rapolicy_ray.envs.cameras import camera_models, project
    from rapolicy_ray.experts import make_expert

    env = make_env("plug-charger", render=False)
    cams = camera_models(env.sim.model)
    out: dict[str, list[float]] = {name: [] for name in cams}
    for seed in range(first_seed, first_seed + episodes):
        env.reset(seed=seed)
        expert = make_expert(env)
        expert.reset(seed)
        for _ in range(env.task.max_steps):
            sim = env.sim
            if np.linalg.norm((sim.pos("charger") - sim.pos("socket"))[:2]) < 0.02:
                s = sim.pos("socket")
                points = np.stack([s, s + [0.001, 0, 0], s + [0, 0.001, 0]])[None]
                for name, cam in cams.items():
                    xy, _ = project(cam, points, env.proprio()[None])
                    # image coordinates span 2 across image_size pixels
                    px_per_mm = np.mean([np.linalg.norm(xy[0, k] - xy[0, 0]) for k in (1, 2)]) / 2 * image_size
                    out[name].append(1.0 / px_per_mm)
            _, term, trunc, _ = env.advance(expert.act())
            if term or trunc:
                break
    env.close()
    return {name: np.array(v) for name, v in out.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=15)
    ap.add_argument("--image-size", type=int, default=96, help="the encoder's square image side (EncoderConfig)")
    args = ap.parse_args()
    for name, mm in mm_per_pixel(args.episodes, args.image_size).items():
        print(f"{name} camera at {args.image_size} px: {len(mm)} insertion frames, {np.median(mm):.2f} mm per pixel at "
              f"the socket (10-90%: {np.percentile(mm, 10):.2f}-{np.percentile(mm, 90):.2f}); the hole's clearance "
              f"of 2.5 mm spans {2.5 / np.median(mm):.2f} pixel")


if __name__ == "__main__":
    main()
