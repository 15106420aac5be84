"""How far the frozen state read-out's millimetres move with its episodes, its ridge and its inputs.

The policy's read-out (``policy/readout.py``, RESULTS section 21.2) is a ridge from [features, proprio] and the
quadratic terms of the task's keypoint channels, fitted on 150 expert episodes of seeds 400,000+ with the ridge at
1e-2 a row; held out it reads plug-charger's charger to socket to 2.9 mm at the median (issue 13 asks 2.0). This
fits it again on the same kind of frames at several sizes (the first N of one cached gather) and ridges, and with
a small MLP on the keypoint channels and proprio beside the ridge (the residual the quadratic terms leave), and
scores every fit on the 15 held-out episodes of ``encoder_error.py`` (seeds 300,000+).

    python benchmarks/readout_sweep.py --task plug-charger --episodes 150 300 600 --ridges 1e-2 1e-3 1e-4
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from encoder_error import (QUANTITIES, TEST_SEED, errors, features, keypoint_inputs, mlp_probe,  # noqa: E402
                           probe_corpus, ridge, with_keypoint_terms)

from rapolicy_ray.envs import PROPRIO_DIM  # noqa: E402
from rapolicy_ray.workflows.pretrain import load_pretrained_encoder  # noqa: E402
from rapolicy_ray.workflows.readout import READOUT_SEED  # noqa: E402


BLOCK = 150  #: episodes a cached gather holds: N episodes are the first N / BLOCK blocks


def gather(encoder, task: str, episodes: int, seed: int, cache: Path) -> dict[str, np.ndarray]:
    """[features, proprio] and the state of ``episodes`` expert episodes from reset seed ``seed`` (cached)."""
    if cache.exists():
        return dict(np.load(cache))
    corpus = probe_corpus(task, episodes, seed, encoder.config.image_size, list(QUANTITIES).index(task))
    out = {"x": features(encoder, corpus, proprio=True), "y": corpus.targets[:, :-PROPRIO_DIM]}
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, **out)
    return out


def gather_blocks(encoder, task: str, episodes: int, cache: Path) -> list[dict[str, np.ndarray]]:
    """The read-out's expert episodes (seeds READOUT_SEED+) in blocks of BLOCK, the first at the read-out's seeds."""
    return [gather(encoder, task, BLOCK, READOUT_SEED + BLOCK * k, cache / f"{task}-train-{READOUT_SEED + BLOCK * k}.npz")
            for k in range(-(-episodes // BLOCK))]


def report(task: str, name: str, pred: np.ndarray, true: np.ndarray) -> None:
    cells = [f"{med:.1f} / {p90:.1f}" + (f" (near {near:.1f})" if near is not None else "")
             for med, p90, near, _ in errors(task, pred, true).values()]
    print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--encoder", default="rapolicy_ray/policy/encoders/default")
    ap.add_argument("--task", default="plug-charger", choices=sorted(QUANTITIES))
    ap.add_argument("--episodes", type=int, nargs="+", default=[150, 300, 600])
    ap.add_argument("--ridges", type=float, nargs="+", default=[1e-2, 1e-3, 1e-4])
    ap.add_argument("--mlp-steps", type=int, default=4000, help="0: no MLP on the residual")
    ap.add_argument("--cache", default="runs/readout-cache")
    args = ap.parse_args()
    encoder = load_pretrained_encoder(args.encoder)
    cache = Path(args.cache)
    blocks = gather_blocks(encoder, args.task, max(args.episodes), cache)
    test = gather(encoder, args.task, 15, TEST_SEED, cache / f"{args.task}-test-15.npz")
    x_test = with_keypoint_terms(encoder, args.task, test["x"])
    print(f"{args.task}: held-out error (15 episodes, seeds {TEST_SEED}+) of read-outs fitted on expert episodes "
          f"of seeds {READOUT_SEED}+; columns: " + ", ".join(QUANTITIES[args.task](test["y"]).keys()))
    for n in args.episodes:
        used = blocks[:-(-n // BLOCK)]
        raw, y = np.concatenate([b["x"] for b in used]), np.concatenate([b["y"] for b in used])
        x = with_keypoint_terms(encoder, args.task, raw)
        for lam in args.ridges:
            predict = ridge(x.astype(np.float64), y.astype(np.float64), lam)
            report(args.task, f"{n} episodes ({len(y)} frames), ridge {lam:g}", predict(x_test), test["y"])
            if args.mlp_steps and lam == args.ridges[-1]:
                k_train, k_test = keypoint_inputs(encoder, args.task, raw), keypoint_inputs(encoder, args.task,
                                                                                             test["x"])
                residual = mlp_probe(k_train, y - predict(x), steps=args.mlp_steps)
                report(args.task, f"{n} episodes, ridge {lam:g} + MLP on the keypoints' residual",
                       predict(x_test) + residual(k_test), test["y"])


if __name__ == "__main__":
    main()
