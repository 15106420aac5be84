"""How far the frozen state read-out's millimetres move with its episodes, its ridge and its inputs.

The policy's read-out (``policy/readout.py``, notebook §21.2) is a ridge from [features, proprio] and the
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
from encoder_error import (NEAR_MM, QUANTITIES, TEST_SEED, errors, features, keypoint_inputs,  # noqa: E402
                           mlp_probe, probe_corpus, ridge, with_keypoint_terms)

from rapolicy_ray.envs import PROPRIO_DIM  # noqa: E402
from rapolicy_ray.policy.config import preset  # noqa: E402
from rapolicy_ray.policy.readout import StateReadout  # noqa: E402
from rapolicy_ray.workflows.pretrain import load_pretrained_encoder  # noqa: E402
from rapolicy_ray.workflows.readout import (MISAIM_SEED, READOUT_SEED, save_readout,  # noqa: E402
                                            task_keypoint_columns)


BLOCK = 150  #: episodes a cached gather holds: N episodes are the first N / BLOCK blocks


def gather(encoder, task: str, episodes: int, seed: int, cache: Path, misaim: float = 0.0) -> dict[str, np.ndarray]:
    """[features, proprio] and the state of ``episodes`` expert episodes from reset seed ``seed`` (cached;
    ``misaim``: the share whose expert aims its placement off)."""
    if cache.exists():
        return dict(np.load(cache))
    corpus = probe_corpus(task, episodes, seed, encoder.config.image_size, list(QUANTITIES).index(task), misaim)
    out = {"x": features(encoder, corpus, proprio=True), "y": corpus.targets[:, :-PROPRIO_DIM]}
    cache.parent.mkdir(parents=True, exist_ok=True)
    np.savez(cache, **out)
    return out


def gather_blocks(encoder, task: str, episodes: int, cache: Path) -> list[dict[str, np.ndarray]]:
    """The read-out's expert episodes (seeds READOUT_SEED+) in blocks of BLOCK, the first at the read-out's seeds."""
    return [gather(encoder, task, BLOCK, READOUT_SEED + BLOCK * k, cache / f"{task}-train-{READOUT_SEED + BLOCK * k}.npz")
            for k in range(-(-episodes // BLOCK))]


def gather_misaimed(encoder, task: str, episodes: int, cache: Path) -> list[dict[str, np.ndarray]]:
    """``episodes`` expert episodes whose expert misaims every placement (seeds MISAIM_SEED+), in blocks of BLOCK."""
    return [gather(encoder, task, BLOCK, MISAIM_SEED + BLOCK * k, cache / f"{task}-misaim-{MISAIM_SEED + BLOCK * k}.npz",
                   misaim=1.0) for k in range(-(-episodes // BLOCK))]


def report_policy_frames(encoder, task: str, name: str, predict, frames: dict[str, np.ndarray]) -> np.ndarray:
    """The fit's error on a policy's own decisions (readout_on_policy.py --save-frames), by the episode's outcome."""
    pred = predict(with_keypoint_terms(encoder, task, frames["x"]).astype(np.float64))
    for label, mask in (("successes", frames["success"]), ("failures", ~frames["success"]),
                        ("tilted > 5 deg", frames["tilt"] > 5)):
        if mask.any():
            report(task, f"{name}, policy frames: {label} ({int(mask.sum())})", pred[mask], frames["y"][mask])
    return pred


def report(task: str, name: str, pred: np.ndarray, true: np.ndarray) -> None:
    cells = [f"{med:.1f} / {p90:.1f}" + (f" (near {near:.1f})" if near is not None else "")
             for med, p90, near, _ in errors(task, pred, true).values()]
    print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


def draw_policy_frames(task: str, fits: list[tuple[str, np.ndarray]], frames: dict[str, np.ndarray], path: str):
    """Each fit's object-to-goal error on the policy's decisions near the goal against the object's tilt."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name = next(n for n in QUANTITIES[task](frames["y"]) if " to " in n)
    true = QUANTITIES[task](frames["y"])[name]
    near = 1000 * np.linalg.norm(true, axis=1) < NEAR_MM
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for (label, pred), colour in zip(fits, ("tab:red", "tab:blue", "tab:green", "tab:purple")):
        err = 1000 * np.linalg.norm(QUANTITIES[task](pred)[name] - true, axis=1)
        ax.scatter(frames["tilt"][near], err[near], s=9, alpha=0.6, color=colour, label=label)
    ax.set(xlabel="tilt of the object in the grip (deg)", ylabel=f"read-out error, {name} (mm)", yscale="log",
           title=f"{task}: the read-out on the policy's decisions within {NEAR_MM:.0f} mm of the goal")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def sweep(args, encoder, blocks, misaimed, test, frames) -> list[tuple[str, np.ndarray]]:
    """Fit and score every (episodes, misaimed episodes, ridge); returns each fit's state on the policy frames."""
    x_test, fits = with_keypoint_terms(encoder, args.task, test["x"]), []
    for n, m in ((n, m) for n in args.episodes for m in args.misaim_episodes):
        used = blocks[:-(-n // BLOCK)] + misaimed[:-(-m // BLOCK)]
        raw, y = np.concatenate([b["x"] for b in used]), np.concatenate([b["y"] for b in used])
        x = with_keypoint_terms(encoder, args.task, raw)
        for lam in args.ridges:
            predict = ridge(x.astype(np.float64), y.astype(np.float64), lam)
            name = f"{n} episodes" + (f" + {m} misaimed" if m else "") + f" ({len(y)} frames), ridge {lam:g}"
            report(args.task, name, predict(x_test), test["y"])
            if frames is not None:
                fits.append((name, report_policy_frames(encoder, args.task, name, predict, frames)))
            if args.mlp_steps and lam == args.ridges[-1]:
                k_train, k_test = keypoint_inputs(encoder, args.task, raw), keypoint_inputs(encoder, args.task,
                                                                                             test["x"])
                residual = mlp_probe(k_train, y - predict(x), steps=args.mlp_steps)
                report(args.task, f"{n} episodes, ridge {lam:g} + MLP on the keypoints' residual",
                       predict(x_test) + residual(k_test), test["y"])
    return fits


def fit_with_policy_frames(args, encoder, blocks, test, frames) -> None:
    """The read-out of ``args.episodes[-1]`` expert episodes plus a policy's own decisions at seeds apart from the
    evaluation's (``--fit-policy-frames``, each repeated ``--policy-weight`` times), scored as the sweep's fits;
    kept at ``--save-readout`` for benchmarks/learning/oracle_sft.py --readout."""
    extra = dict(np.load(args.fit_policy_frames))
    used = blocks[:-(-args.episodes[-1] // BLOCK)]
    raw = np.concatenate([b["x"] for b in used] + [extra["x"]] * args.policy_weight)
    y = np.concatenate([b["y"] for b in used] + [extra["y"]] * args.policy_weight)
    readout = StateReadout(encoder.feature_dim, y.shape[1], args.task, preset("default").policy.state_readout,
                           task_keypoint_columns(encoder, args.task))
    readout.fit(raw[:, :-PROPRIO_DIM], raw[:, -PROPRIO_DIM:], y, args.ridges[-1])

    def predict(x):
        return readout.state(x[:, :-PROPRIO_DIM], x[:, -PROPRIO_DIM:])
    name = (f"{args.episodes[-1]} episodes + {len(extra['y'])} policy decisions x {args.policy_weight}, ridge "
            f"{args.ridges[-1]:g}")
    report(args.task, name, predict(test["x"]), test["y"])
    if frames is not None:
        for label, mask in (("successes", frames["success"]), ("failures", ~frames["success"])):
            if mask.any():
                report(args.task, f"{name}, policy frames: {label} ({int(mask.sum())})", predict(frames["x"][mask]),
                       frames["y"][mask])
    if args.save_readout:
        save_readout(readout, Path(args.save_readout), {"task": args.task, "policy_frames": args.fit_policy_frames,
                                                         "policy_weight": str(args.policy_weight)})
        print(f"kept {args.save_readout}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--encoder", default="rapolicy_ray/policy/encoders/default")
    ap.add_argument("--task", default="plug-charger", choices=sorted(QUANTITIES))
    ap.add_argument("--episodes", type=int, nargs="+", default=[150, 300, 600])
    ap.add_argument("--ridges", type=float, nargs="+", default=[1e-2, 1e-3, 1e-4])
    ap.add_argument("--mlp-steps", type=int, default=4000, help="0: no MLP on the residual")
    ap.add_argument("--cache", default="runs/readout-cache")
    ap.add_argument("--misaim-episodes", type=int, nargs="+", default=[0],
                    help="add this many episodes whose expert misaims its placement (PretrainConfig.misaim_share)")
    ap.add_argument("--policy-frames", metavar="NPZ",
                    help="also score every fit on a policy's decisions (readout_on_policy.py --save-frames)")
    ap.add_argument("--fit-policy-frames", metavar="NPZ", help="also fit on the largest expert count plus these "
                    "policy decisions (readout_on_policy.py --save-frames --seed S, seeds apart from the evaluation's)")
    ap.add_argument("--policy-weight", type=int, default=1, help="times each policy decision is repeated in that fit")
    ap.add_argument("--save-readout", metavar="PATH", help="keep that fit (benchmarks/learning/oracle_sft.py --readout)")
    ap.add_argument("--png", help="with --policy-frames: draw each fit's error there against the object's tilt")
    args = ap.parse_args()
    encoder = load_pretrained_encoder(args.encoder)
    cache = Path(args.cache)
    blocks = gather_blocks(encoder, args.task, max(args.episodes), cache)
    test = gather(encoder, args.task, 15, TEST_SEED, cache / f"{args.task}-test-15.npz")
    misaimed = gather_misaimed(encoder, args.task, max(args.misaim_episodes), cache)
    frames = None if args.policy_frames is None else dict(np.load(args.policy_frames))
    print(f"{args.task}: held-out error (15 episodes, seeds {TEST_SEED}+) of read-outs fitted on expert episodes "
          f"of seeds {READOUT_SEED}+; columns: " + ", ".join(QUANTITIES[args.task](test["y"]).keys()))
    fits = sweep(args, encoder, blocks, misaimed, test, frames)
    if args.fit_policy_frames:
        fit_with_policy_frames(args, encoder, blocks, test, frames)
    if args.png and fits:
        draw_policy_frames(args.task, fits, frames, args.png)


if __name__ == "__main__":
    main()
