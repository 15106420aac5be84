"""One task's encoder, trained from scratch on a chosen corpus, scored as encoder_error.py scores (held-out mm).

A quick bench for what limits the frozen encoder (the notebook section 1): the CNN's keypoint map, the
number of distinct scenes (episodes) against the number of frames (stride), the training steps. Both camera
CNNs and a linear head over [features, proprio] are trained on the task's corpus (seeds 100,000+), then a
ridge probe is fitted on 30 other episodes (200,000+) and scored on 15 more (300,000+).

    python benchmarks/encoder_ablation.py --episodes 180 --stride 2 --steps 3000 --arch new [--task plug-charger]
        [--targets state|rel] [--seed 0]
        [--near-goal-mm 30 --near-stride 1] [--image-size 128] [--shift 4] [--cosine] [--arch sharp|wide]
        [--keypoints 0.01]
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

from encoder_error import PROBE_FRAMES, errors, ridge
from keypoints import POINTS, project
from rapolicy_ray.envs import PROPRIO_DIM
from rapolicy_ray.policy.encoder import CameraCNN
from rapolicy_ray.policy.state_features import geometry_of, hand_frame_positions, state_features
from rapolicy_ray.workflows.pretrain import gather_corpus

#: name -> (channels, strides): the encoder before issue 13 (a 6 x 6 keypoint map) and the one shipped now (24 x 24).
ARCHS = {"old": ((16, 32, 64, 64), (2, 2, 2, 2), False), "new": ((32, 32, 32, 32), (2, 2, 1, 1), False),
         "sharp": ((32, 32, 32, 32), (2, 2, 1, 1), True),  # "new" + a learnt soft-argmax temperature per channel
         "wide": ((64, 64, 64, 64), (2, 2, 1, 1), False)}  # "new" at twice the channels (64 keypoints a camera)


class TwoCameras(torch.nn.Module):
    def __init__(self, channels, strides, temperature):
        super().__init__()
        self.wrist = CameraCNN(channels, 128, strides, temperature)
        self.scene = CameraCNN(channels, 128, strides, temperature)

    def forward(self, wrist: np.ndarray, scene: np.ndarray) -> torch.Tensor:
        return torch.cat([self.wrist(torch.from_numpy(wrist)), self.scene(torch.from_numpy(scene))], 1)

    def forward_with_keypoints(self, wrist: np.ndarray, scene: np.ndarray):
        """(features (B, 256), {camera: (B, C, 2) soft-argmax x, y})."""
        (fw, kw), (fs, ks) = (cnn.forward_with_keypoints(torch.from_numpy(img))
                              for cnn, img in ((self.wrist, wrist), (self.scene, scene)))
        return torch.cat([fw, fs], 1), {"wrist": kw, "scene": ks}


def keypoint_loss(kps: dict, targets: dict, idx: np.ndarray, image_size: int) -> torch.Tensor:
    """Mean squared pixel error of each camera's first K soft-argmax channels against where the task's K objects
    are in that camera (keypoints.project), over the objects in view: a keypoint head."""
    total, count = 0.0, 0
    for name, (where, visible) in targets.items():
        k = where.shape[1]
        err = (kps[name][:, :k] - torch.from_numpy(where[idx]).float()) * (image_size / 2)  # grid units -> pixels
        mask = torch.from_numpy(visible[idx]).float()
        total = total + ((err ** 2).sum(-1) * mask).sum()
        count += float(mask.sum())
    return total / max(count, 1.0)


def features(enc: TwoCameras, c) -> np.ndarray:
    with torch.no_grad():
        f = np.concatenate([enc(c.wrist[i:i + 256], c.scene[i:i + 256]).numpy() for i in range(0, len(c.targets), 256)])
    return np.c_[f, c.targets[:, -PROPRIO_DIM:]]


def supervised_keypoints(enc: TwoCameras, c, k: int) -> np.ndarray:
    """The keypoint head's channels (each camera's first ``k`` soft-argmax x, y), their squares and products, and
    the proprio: a quadratic readout of where the head places the objects (the scene camera's pixels map to the
    table through a perspective, not linearly)."""
    with torch.no_grad():
        kp = np.concatenate([np.c_[tuple(torch.cat([cnn.keypoints(torch.from_numpy(img[i:i + 256]))[j][:, :k]
                                                       for j in (0, 1)], 1).numpy()
                                         for cnn, img in ((enc.wrist, c.wrist), (enc.scene, c.scene)))]
                             for i in range(0, len(c.targets), 256)])
    x = np.c_[kp, c.targets[:, -PROPRIO_DIM:]]
    rows, cols = np.triu_indices(x.shape[1])
    return np.c_[x, x[:, rows] * x[:, cols]]


def regression_targets(task: str, targets: np.ndarray, kind: str) -> np.ndarray:
    """What the CNNs learn to predict: the privileged state + proprio ("state", as pretrain-encoder), or that
    with the task's goal-relative geometry and tanh(position / 5 mm) before the proprio ("rel": the state-rel
    preset's features, which weigh a millimetre near contact as much as centimetres far away)."""
    if kind == "state":
        return targets
    state, proprio = targets[:, :-PROPRIO_DIM], targets[:, -PROPRIO_DIM:]
    if kind == "hand":  # the state, and the goal-relative positions in the hand's frame
        return np.c_[state, hand_frame_positions(task, state, proprio), proprio].astype(np.float32)
    return np.c_[state_features(task, 0.005, state, proprio), proprio].astype(np.float32)


def random_shift(images: np.ndarray, pad: int, rng: np.random.Generator) -> np.ndarray:
    """Each image (B, S, S, 3) moved by up to +-pad pixels in x and y, edges repeated (DrQ's augmentation, Kostrikov
    et al. 2020): a translation keeps what lies between two things in one view, the offsets the probe scores."""
    if pad == 0:
        return images
    size = images.shape[1]
    padded = np.pad(images, ((0, 0), (pad, pad), (pad, pad), (0, 0)), mode="edge")
    dy, dx = rng.integers(0, 2 * pad + 1, (2, len(images)))
    return np.stack([padded[i, y:y + size, x:x + size] for i, (y, x) in enumerate(zip(dy, dx))])


def train(corpus, arch: str, steps: int, batch: int = 32, seed: int = 0, targets: str = "state",
          shift: int = 0, cosine: bool = False, keypoint_weight: float = 0.0) -> tuple[TwoCameras, object]:
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    enc, y = TwoCameras(*ARCHS[arch]), regression_targets(corpus.task, corpus.targets, targets)
    mu, sd = y.mean(0), y.std(0) + 1e-3
    head = torch.nn.Linear(256 + PROPRIO_DIM, y.shape[1])
    opt = torch.optim.AdamW(list(enc.parameters()) + list(head.parameters()), lr=1e-3, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps) if cosine else None  # as pretrain-encoder
    size = corpus.wrist.shape[1]
    grid = size // int(np.prod(ARCHS[arch][1]))
    where = (project(corpus.task, corpus.targets[:, :-PROPRIO_DIM], corpus.targets[:, -PROPRIO_DIM:], grid)
             if keypoint_weight > 0 else {})
    t0 = time.time()
    for step in range(steps):
        idx = rng.integers(0, len(y), batch)
        target = torch.from_numpy((y[idx] - mu) / sd)
        wrist, scene = random_shift(corpus.wrist[idx], shift, rng), random_shift(corpus.scene[idx], shift, rng)
        feats, kps = enc.forward_with_keypoints(wrist, scene)
        loss = ((head(torch.cat([feats, target[:, -PROPRIO_DIM:]], 1)) - target) ** 2).mean()
        if keypoint_weight > 0:
            kp = keypoint_loss(kps, where, idx, size)
            loss = loss + keypoint_weight * kp
        opt.zero_grad()
        loss.backward()
        opt.step()
        if sched is not None:
            sched.step()
        if step % 500 == 0 or step == steps - 1:
            print(f"{arch} step {step}: training loss {loss.item():.3f}"
                  + (f" (keypoints {kp.item():.2f} px^2)" if keypoint_weight > 0 else "")
                  + f" ({time.time() - t0:.0f} s)", flush=True)

    def predict(x: np.ndarray) -> np.ndarray:
        """The trained head on [features, proprio] (``features``), in the targets' units."""
        proprio = torch.from_numpy((x[:, -PROPRIO_DIM:] - mu[-PROPRIO_DIM:]) / sd[-PROPRIO_DIM:]).float()
        with torch.no_grad():
            out = head(torch.cat([torch.from_numpy(x[:, :-PROPRIO_DIM]), proprio], 1)).numpy()
        return out * sd + mu
    return enc, predict


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="plug-charger")
    ap.add_argument("--episodes", type=int, default=180, help="training episodes (distinct scenes)")
    ap.add_argument("--stride", type=int, default=2, help="keep every k-th frame of each episode")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--arch", default="new", choices=sorted(ARCHS))
    ap.add_argument("--targets", default="state", choices=("state", "rel", "hand"),
                    help="what the CNNs regress (hand: + the goal-relative positions in the hand's frame)")
    ap.add_argument("--near-goal-mm", type=float, default=0.0, help="within this of the goal keep --near-stride")
    ap.add_argument("--near-stride", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0, help="the CNNs' initialisation and batch order (not the corpus)")
    ap.add_argument("--image-size", type=int, default=96, help="both cameras' side in pixels (the shipped: 96)")
    ap.add_argument("--shift", type=int, default=0, help="random shifts of up to this many pixels while training")
    ap.add_argument("--cosine", action="store_true", help="decay the lr to 0 by a cosine (as pretrain-encoder)")
    ap.add_argument("--keypoints", type=float, default=0.0,
                    help="weight of a keypoint head: each camera's first channels on the task's objects (px^2)")
    ap.add_argument("--save", default="", help="write the trained CNNs' state dict here (torch.save)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    base = PROBE_FRAMES  # the probes' frames; the corpus sets its own stride below
    t0 = time.time()
    corpus = gather_corpus(args.task, dataclasses.replace(base, episodes_per_task=args.episodes, seed=100_000,
                                                          frame_stride=args.stride, near_goal_m=args.near_goal_mm / 1000,
                                                          near_goal_stride=args.near_stride), args.image_size, 0)
    print(f"corpus gathered in {time.time() - t0:.0f} s", flush=True)
    probe = gather_corpus(args.task, dataclasses.replace(base, episodes_per_task=30, seed=200_000), args.image_size, 0)
    test = gather_corpus(args.task, dataclasses.replace(base, episodes_per_task=15, seed=300_000), args.image_size, 0)
    print(f"{args.task}: {args.episodes} episodes at stride {args.stride} = {len(corpus.targets)} frames", flush=True)
    enc, head = train(corpus, args.arch, args.steps, seed=args.seed, targets=args.targets, shift=args.shift,
                      cosine=args.cosine, keypoint_weight=args.keypoints)
    f_corpus, f_test = features(enc, corpus), features(enc, test)
    readouts = {"ridge probe fitted on 30 other episodes (as encoder_error.py)":
                ridge(features(enc, probe), probe.targets)(f_test),
                f"ridge fitted on the {args.episodes} training episodes": ridge(f_corpus, corpus.targets)(f_test)}
    if args.keypoints > 0:
        k = len(POINTS[args.task])
        readouts[f"quadratic ridge on the keypoint head's channels alone ({args.episodes} training episodes)"] = ridge(
            supervised_keypoints(enc, corpus, k), corpus.targets)(supervised_keypoints(enc, test, k))
    if args.save:
        torch.save(enc.state_dict(), args.save)
    if args.targets != "rel":  # the head predicts the state itself (rel: its goal-relative transform)
        readouts["the CNNs' own head (held-out frames)"] = head(f_test)
        readouts["the CNNs' own head (training frames)"] = head(f_corpus)
    for what, pred in readouts.items():
        true = corpus.targets if "training frames" in what else test.targets
        print(f"-- {what}:")
        for name, (med, p90, near, n) in errors(args.task, pred, true).items():
            print(f"{name}: median {med:.1f}, p90 {p90:.1f}" + (f", near the goal {near:.1f} ({n})" if near else ""))
        if args.targets == "hand" and "own head" in what:
            print_hand_frame(args.task, pred, true)


def print_hand_frame(task: str, pred: np.ndarray, true: np.ndarray) -> None:
    """The own head's hand-frame object-to-goal error (mm; a rotation keeps lengths, so it is the world error of
    a readout that turns it back with the exact proprio)."""
    state_dim = true.shape[1] - PROPRIO_DIM
    truth = hand_frame_positions(task, true[:, :state_dim], true[:, -PROPRIO_DIM:])
    dims = [d for _, _, d in geometry_of(task).positions]
    start = state_dim + sum(dims[:-1])  # the last relation is object -> goal
    e = 1000 * np.linalg.norm(pred[:, start:start + 2] - truth[:, sum(dims[:-1]):sum(dims[:-1]) + 2], axis=1)
    near = 1000 * np.linalg.norm(truth[:, sum(dims[:-1]):sum(dims[:-1]) + 2], axis=1) < 30
    print(f"object to goal (xy, hand frame): median {np.median(e):.1f}, p90 {np.percentile(e, 90):.1f}, "
          f"near the goal {np.median(e[near]):.1f} ({int(near.sum())})")


if __name__ == "__main__":
    main()
