"""Read a saved keypoint-head encoder of encoder_ablation.py (``--keypoints W --save FILE``) on held-out frames.

Prints each camera's keypoint-head error in pixels where its objects are in view, and charger-to-socket (mm) from
quadratic ridges on the head's channels fitted on other episodes: on every frame, and on the frames near the goal
alone (the wrist camera's view of the socket is what can give millimetres there).

    python benchmarks/keypoint_readout.py FILE [--task plug-charger] [--arch new] [--fit-episodes 150]
"""
from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import torch

from encoder_ablation import ARCHS, TwoCameras, supervised_keypoints
from encoder_error import NEAR_MM, PROBE_FRAMES, errors, ridge
from keypoints import POINTS, project
from rapolicy_ray.envs import PROPRIO_DIM
from rapolicy_ray.workflows.pretrain import gather_corpus


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--task", default="plug-charger")
    ap.add_argument("--arch", default="new", choices=sorted(ARCHS))
    ap.add_argument("--fit-episodes", type=int, default=150)
    args = ap.parse_args()
    torch.set_num_threads(1)
    enc = TwoCameras(*ARCHS[args.arch])
    enc.load_state_dict(torch.load(args.file, weights_only=True))
    enc.eval()
    base = PROBE_FRAMES  # the probes' frames; the corpus sets its own stride below
    fit = gather_corpus(args.task, dataclasses.replace(base, episodes_per_task=args.fit_episodes, seed=200_000), 96, 0)
    test = gather_corpus(args.task, dataclasses.replace(base, episodes_per_task=15, seed=300_000), 96, 0)
    k, grid = len(POINTS[args.task]), 96 // int(np.prod(ARCHS[args.arch][1]))
    where = project(args.task, test.targets[:, :-PROPRIO_DIM], test.targets[:, -PROPRIO_DIM:], grid)
    with torch.no_grad():
        for name, cnn, img in (("wrist", enc.wrist, test.wrist), ("scene", enc.scene, test.scene)):
            kx, ky, _ = cnn.keypoints(torch.from_numpy(img))
            err = np.linalg.norm(torch.stack([kx[:, :k], ky[:, :k]], -1).numpy() - where[name][0], axis=-1) * 48
            for j in range(k):
                seen = where[name][1][:, j]
                print(f"{name} keypoint {j}: median {np.median(err[seen, j]):.2f} px, p90 "
                      f"{np.percentile(err[seen, j], 90):.2f} px ({int(seen.sum())} frames in view)")
    x_fit, x_test = supervised_keypoints(enc, fit, k), supervised_keypoints(enc, test, k)
    near = lambda c: 1000 * np.linalg.norm(c.targets[:, 0:2] - c.targets[:, 6:8], axis=1) < NEAR_MM  # noqa: E731
    for what, mask_fit, mask_test in (("every frame", slice(None), slice(None)),
                                      ("fitted and scored near the goal only", near(fit), near(test))):
        pred = ridge(x_fit[mask_fit], fit.targets[mask_fit])(x_test[mask_test])
        med, p90, near_med, n = errors(args.task, pred, test.targets[mask_test])["charger to socket (xy)"]
        print(f"charger to socket, quadratic ridge on the keypoint head ({what}): median {med:.1f}, p90 {p90:.1f}"
              + (f", near the goal {near_med:.1f} ({n})" if near_med else "") + " mm")


if __name__ == "__main__":
    main()
