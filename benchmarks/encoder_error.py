"""What the frozen encoder's features carry, in millimetres, on frames of seeds it never saw.

A linear probe (ridge regression, closed form) from the frozen features to each task's privileged state is
fitted on frames of one set of seeds and scored on frames of another, both apart from the encoder's corpus,
the demo and the evaluation seeds. The probe reads what the policy reads: the features and the proprio
(the gripper's exact pose; ``--no-proprio``: the features alone). Per task, the median and 90th-percentile
error of each object's position (with the gripper's pose known, the error of where the object is relative
to the gripper), of the object relative to its goal (xy), and of its heading.

``--probe keypoints`` adds, for an encoder whose features carry its keypoint channels, the squares and products of
the task's keypoint channels (both cameras) and the proprio to the ridge's inputs: the scene camera's pixels map to
the table through a perspective, which a linear probe cannot undo and the policy's MLP can.

``--readout POLICY_DIR`` scores instead the frozen state read-out a policy checkpoint carries
(``PolicyConfig.state_readout``, fitted on seeds 400,000+ when its SFT ran) on the same held-out frames, for its
task: ENCODER_DIR is then ignored (the checkpoint holds its encoder). ``--kept-readouts`` scores the read-outs
ENCODER_DIR keeps beside its weights (``readouts/TASK.safetensors``, what the ``default`` preset's SFT loads).

    python benchmarks/encoder_error.py ENCODER_DIR [--train-episodes 30] [--test-episodes 15] [--no-proprio]
        [--probe ridge|mlp|keypoints]
    python benchmarks/encoder_error.py - --readout runs/.../policy
    python benchmarks/encoder_error.py rapolicy_ray/policy/encoders/default --kept-readouts
"""
from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np
import torch

from rapolicy_ray.envs import PROPRIO_DIM
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.policy.readout import ReadoutEncoder, quadratic_terms, ridge_fit
from rapolicy_ray.workflows.pretrain import gather_corpus, load_pretrained_encoder
from rapolicy_ray.workflows.readout import PROBE_FRAMES, read_readout, readout_path, task_keypoint_columns

TRAIN_SEED, TEST_SEED = 200_000, 300_000  # the corpus uses 100,000+, demos 0+, evaluation its own range


def probe_corpus(task: str, episodes: int, seed: int, image_size: int, task_index: int = 0, misaim: float = 0.0):
    """``episodes`` expert episodes of ``task`` from reset seed ``seed`` on, as the probes read them (``misaim``:
    the share whose expert aims its placement off, ``PretrainConfig.misaim_share``)."""
    cfg = replace(PROBE_FRAMES, episodes_per_task=episodes, seed=seed, misaim_share=misaim)
    return gather_corpus(task, cfg, image_size, task_index)


def plug(t):   # charger pose (0:6), socket xy (6:8), socket yaw (sin, cos: 8:10)
    charger, socket = np.arctan2(t[:, 3], t[:, 4]), np.arctan2(t[:, 8], t[:, 9])
    # The prong and the hole are both symmetric under a half turn: what the insertion needs is the heading mod 180.
    return {"charger position": t[:, 0:3], "charger to socket (xy)": t[:, 0:2] - t[:, 6:8],
            "charger yaw (deg)": charger, "socket yaw (deg, mod 180)": socket,
            "charger heading against the socket (deg, mod 180)": charger - socket}


def banana(t):  # banana pose (0:6), basket position (6:9)
    return {"banana position": t[:, 0:3], "banana to basket (xy)": t[:, 0:2] - t[:, 6:8],
            "banana yaw (deg)": np.arctan2(t[:, 3], t[:, 4])}


def stack(t):   # yellow pose (0:6), green pose (6:12)
    return {"yellow block position": t[:, 0:3], "yellow to green block": t[:, 0:3] - t[:, 6:9],
            "yellow yaw (deg, mod 90)": np.arctan2(t[:, 3], t[:, 4])}


def wipe(t):    # eraser pose (0:6), board position (6:9), marks (x, y, present)...
    return {"eraser position": t[:, 0:3], "eraser to first mark (xy)": t[:, 0:2] - t[:, 9:11],
            "eraser yaw (deg, mod 180)": np.arctan2(t[:, 3], t[:, 4])}


QUANTITIES = {"plug-charger": plug, "pick-banana": banana, "stack-blocks": stack, "wipe-whiteboard": wipe}


def features(encoder, corpus, proprio: bool = True) -> np.ndarray:
    """The frozen features of every frame of ``corpus`` (and its proprio, the targets' last PROPRIO_DIM)."""
    out = []
    with torch.no_grad():
        for i in range(0, len(corpus.targets), 256):
            p = encoder.prompts.index(corpus.instructions[i:i + 256])
            out.append(encoder(torch.from_numpy(corpus.wrist[i:i + 256]), torch.from_numpy(corpus.scene[i:i + 256]),
                               p).numpy())
    f = np.concatenate(out)
    return np.c_[f, corpus.targets[:, -PROPRIO_DIM:]] if proprio else f


def with_keypoint_terms(encoder, task: str, x: np.ndarray) -> np.ndarray:
    """[features, proprio] ``x`` with the squares and products of the task's keypoint channels (wrist and scene x, y,
    where ``EncoderConfig.keypoint_features`` puts them in the features) and the proprio appended."""
    if encoder.config.keypoint_features == 0:
        raise ValueError("--probe keypoints needs an encoder whose features carry its keypoint channels "
                         "(EncoderConfig.keypoint_features > 0); use --probe ridge for this one")
    return np.c_[x, quadratic_terms(keypoint_inputs(encoder, task, x))]


def keypoint_inputs(encoder, task: str, x: np.ndarray) -> np.ndarray:
    """The task's keypoint channels (both cameras) and the proprio of [features, proprio] ``x``: what the quadratic
    terms are made of."""
    return np.c_[x[:, list(task_keypoint_columns(encoder, task))], x[:, -PROPRIO_DIM:]]


def ridge(x: np.ndarray, y: np.ndarray, lam: float = 1e-2):
    """Closed-form ridge on standardised inputs (the state read-out's, ``ridge_fit``); returns predict(x)."""
    mu, sd, w = ridge_fit(x, y, lam)
    return lambda q: np.c_[(q - mu) / sd, np.ones(len(q))] @ w


def mlp_probe(x: np.ndarray, y: np.ndarray, steps: int = 2000, seed: int = 0):
    """A two-layer MLP (256 wide) on standardised inputs and targets, AdamW 1e-3, batch 256: what the policy's
    MLP could read off the features, where the ridge probe reads only what is linear in them. Returns predict(x)."""
    torch.manual_seed(seed)
    mu, sd, ym, ys = x.mean(0), x.std(0) + 1e-6, y.mean(0), y.std(0) + 1e-6
    xt, yt = torch.from_numpy(((x - mu) / sd).astype(np.float32)), torch.from_numpy(((y - ym) / ys).astype(np.float32))
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1], 256), torch.nn.SiLU(), torch.nn.Linear(256, 256),
                              torch.nn.SiLU(), torch.nn.Linear(256, y.shape[1]))
    opt = torch.optim.AdamW(net.parameters(), lr=1e-3, weight_decay=1e-4)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        idx = torch.from_numpy(rng.integers(0, len(x), 256))
        loss = ((net(xt[idx]) - yt[idx]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    net.eval()

    def predict(q: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.from_numpy(((q - mu) / sd).astype(np.float32))).numpy() * ys + ym
    return predict


#: "Near the goal": frames whose true object-to-goal distance (xy) is under this (mm): where insertion, placing and
#: stacking are decided and millimetres count.
NEAR_MM = 30.0


def errors(task: str, pred: np.ndarray, true: np.ndarray) -> dict[str, tuple[float, float, float | None, int]]:
    """Quantity -> (median, p90, median near the goal, frames near the goal): mm for positions, degrees for
    headings (mod the object's symmetry); "near" only for the object-to-goal quantity (None elsewhere)."""
    out = {}
    for (name, p), t in zip(QUANTITIES[task](pred).items(), QUANTITIES[task](true).values()):
        if "(deg" in name:  # a heading, modulo the object's symmetry (a cube looks the same every 90 degrees)
            period = math.radians(float(name.split("mod ")[1].rstrip(")"))) if "mod" in name else 2 * math.pi
            e = np.degrees(np.abs(np.angle(np.exp(1j * (p - t) * 2 * math.pi / period)))) * period / (2 * math.pi)
        else:
            e = 1000 * np.linalg.norm(p - t, axis=1)
        near, n = None, 0
        if " to " in name:
            mask = 1000 * np.linalg.norm(t[:, :2], axis=1) < NEAR_MM  # xy: a stacked block sits a block above
            n = int(mask.sum())
            near = float(np.median(e[mask])) if n else None
        out[name] = (float(np.median(e)), float(np.percentile(e, 90)), near, n)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("encoder")
    ap.add_argument("--train-episodes", type=int, default=30)
    ap.add_argument("--test-episodes", type=int, default=15)
    ap.add_argument("--no-proprio", action="store_true", help="the probe reads the features alone")
    ap.add_argument("--probe", default="ridge", choices=("ridge", "mlp", "keypoints"),
                    help="linear (ridge), a two-layer MLP, or a ridge with the keypoint channels' quadratic terms")
    ap.add_argument("--task", action="append", choices=sorted(QUANTITIES), help="only these tasks (default: all)")
    ap.add_argument("--readout", metavar="POLICY_DIR", help="score this checkpoint's frozen state read-out instead")
    ap.add_argument("--kept-readouts", action="store_true", help="score the read-outs ENCODER keeps instead")
    args = ap.parse_args()
    if args.readout:
        return score_readout(args.readout, args.test_episodes)
    encoder = load_pretrained_encoder(args.encoder)
    if args.kept_readouts:
        return score_kept_readouts(args.encoder, encoder, args.test_episodes, args.task)
    size = encoder.config.image_size
    reads = "features" if args.no_proprio else "features + proprio"
    kind = {"ridge": "linear probe", "mlp": "MLP probe", "keypoints": "ridge probe with keypoint quadratic terms"}[args.probe]
    print(f"encoder {args.encoder}: {kind} ({reads}) fitted on {args.train_episodes} episodes per task, "
          f"scored on {args.test_episodes} others (held-out seeds)")
    print_header()
    for i, task in enumerate(QUANTITIES):
        if args.task and task not in args.task:
            continue
        train = probe_corpus(task, args.train_episodes, TRAIN_SEED, size, i)
        test = probe_corpus(task, args.test_episodes, TEST_SEED, size, i)
        x_train, x_test = features(encoder, train, not args.no_proprio), features(encoder, test, not args.no_proprio)
        if args.probe == "keypoints":
            x_train, x_test = with_keypoint_terms(encoder, task, x_train), with_keypoint_terms(encoder, task, x_test)
        predict = (mlp_probe if args.probe == "mlp" else ridge)(x_train, train.targets)
        print_rows(task, predict(x_test), test.targets)


def print_header() -> None:
    print(f"| task | quantity | median | 90th percentile | median within {NEAR_MM:.0f} mm of the goal (frames) |\n"
          "| --- | --- | --- | --- | --- |")


def print_rows(task: str, pred: np.ndarray, true: np.ndarray) -> None:
    for name, (med, p90, near, n) in errors(task, pred, true).items():
        unit = "deg" if "(deg" in name else "mm"
        near_text = f"{near:.1f} {unit} ({n})" if near is not None else ""
        print(f"| {task} | {name} | {med:.1f} {unit} | {p90:.1f} {unit} | {near_text} |", flush=True)


def score_readout(policy_dir: str, test_episodes: int) -> None:
    """The held-out error of a checkpoint's state read-out (the same test frames as the probes)."""
    policy = Policy.load(policy_dir)
    if not isinstance(policy.encoder, ReadoutEncoder):
        raise SystemExit(f"{policy_dir} carries no state read-out (PolicyConfig.state_readout is None)")
    task, base = policy.task, policy.encoder.base
    test = probe_corpus(task, test_episodes, TEST_SEED, base.config.image_size, list(QUANTITIES).index(task))
    proprio = test.targets[:, -PROPRIO_DIM:]
    pred = policy.encoder.readout.state(features(base, test, proprio=False), proprio)
    print(f"{policy_dir}: its state read-out, scored on {test_episodes} held-out episodes of {task}")
    print_header()
    print_rows(task, pred, test.targets)


def score_kept_readouts(directory: str, encoder, test_episodes: int, tasks) -> None:
    """The held-out error of each read-out ``directory`` keeps (the same test frames as the probes)."""
    print_header()
    for i, task in enumerate(QUANTITIES):
        path = readout_path(directory, task)
        if (tasks and task not in tasks) or not path.exists():
            continue
        readout, recipe = read_readout(path, encoder, task, 0.005)
        print(f"<!-- {path}: {recipe} -->")
        test = probe_corpus(task, test_episodes, TEST_SEED, encoder.config.image_size, i)
        proprio = test.targets[:, -PROPRIO_DIM:]
        print_rows(task, readout.state(features(encoder, test, proprio=False), proprio), test.targets)


if __name__ == "__main__":
    main()
