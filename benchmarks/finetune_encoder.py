"""The shipped encoder's CNNs fine-tuned on one task's expert frames, and the millimetres its read-out then reads.

    python benchmarks/finetune_encoder.py --task plug-charger --steps 3000 --out runs/ft-encoder/plug-charger

The frozen features read plug-charger's charger to socket to 1.8 mm held out through the ridge read-out, and no
read-out of them reads better (RESULTS §22-23); an actor trained on the exact state drops from 36 to 14 of 50 on
that read-out (RESULTS §24). This asks whether the encoder itself can carry more for one task: its two CNNs
(the language pooling frozen) trained further, as in pretraining (the linear state regression from [features,
proprio] in units of the corpus std, the keypoint head at 0.01, +-10% colour jitter), on the frames the read-out
is fitted on (600 expert episodes, seeds 400,000+, every second frame), the weights of the best of its held-out
checks kept (6 episodes of seeds 470,000+). Then the read-out of the `default` preset is fitted anew on the same
frames and both are scored on the 15 held-out episodes of ``encoder_error.py`` (seeds 300,000+), against the
shipped encoder scored the same way. The fine-tuned encoder is saved with its read-out (``readouts/TASK``, the
recipe an SFT looks for), so `rapolicy sft --encoder OUT` and `rapolicy train --encoder OUT` use it.

Session 24, 08:05, registered before its first run: 3,000 steps on plug-charger take charger to socket held out
from the shipped encoder's 1.8 mm to 1.4 mm or below at the median; wrong at 1.7 mm or above.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from encoder_error import PROBE_FRAMES, TEST_SEED, errors, probe_corpus  # noqa: E402

from rapolicy_ray.core.progress import bar as progress_bar  # noqa: E402
from rapolicy_ray.envs import PROPRIO_DIM, TASKS  # noqa: E402
from rapolicy_ray.policy.config import PretrainConfig, preset  # noqa: E402
from rapolicy_ray.policy.policy import with_readout  # noqa: E402
from rapolicy_ray.workflows.pretrain import (SHIPPED_ENCODER, PretrainHeads, Standardise,  # noqa: E402
                                             gather_corpus, load_pretrained_encoder, save_pretrained, state_loss,
                                             validation_mse)
from rapolicy_ray.workflows.readout import (READOUT_SEED, readout_path, readout_recipe,  # noqa: E402
                                            save_readout, task_keypoint_columns)

VAL_SEED = 470_000  #: the stopping rule's episodes: apart from the read-out's, its misaimed ones and the probes'


def corpus(task: str, episodes: int, seed: int, image_size: int, bar):
    """Expert frames as the read-out is fitted on (the probes' frames: noise 0 / 0.3 / 0.6, every second frame),
    with the keypoints the pretraining's head is trained on."""
    cfg = dataclasses.replace(PROBE_FRAMES, episodes_per_task=episodes, seed=seed,
                              keypoint_weight=PretrainConfig().keypoint_weight)
    return gather_corpus(task, cfg, image_size, 0, bar)


def encode(encoder, c) -> np.ndarray:
    with torch.no_grad():
        return encoder.encode_arrays(c.wrist, c.scene, c.instructions)


def fit_and_score(encoder, task: str, train, test) -> tuple[object, dict]:
    """The `default` preset's read-out of ``task`` fitted on ``train``'s frames; its held-out errors on ``test``."""
    cfg = preset("default").policy
    readout_encoder = with_readout(encoder, task, TASKS[task].state_dim, cfg, task_keypoint_columns(encoder, task))
    proprio, state = train.targets[:, -PROPRIO_DIM:], train.targets[:, :-PROPRIO_DIM]
    readout_encoder.readout.fit(encode(encoder, train), proprio, state, cfg.readout_ridge)
    pred = readout_encoder.readout.state(encode(encoder, test), test.targets[:, -PROPRIO_DIM:])
    return readout_encoder.readout, errors(task, pred, test.targets[:, :-PROPRIO_DIM])


def finetune(encoder, train, val, steps: int, lr: float, batch: int, seed: int) -> tuple[int, float]:
    """The encoder's CNNs trained further on ``train`` (best held-out step kept); (that step, its error)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    norm = Standardise([train])
    heads = PretrainHeads(encoder.feature_dim, encoder.config.language_dim, {train.task: train.targets.shape[1]},
                          len(encoder.prompts.prompts))
    params = [*encoder.wrist.parameters(), *encoder.scene.parameters(), *heads.parameters()]
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    pre = PretrainConfig()
    encoder.train()
    best = (validation_mse(encoder, heads, norm, [val]), 0, {k: t.clone() for k, t in encoder.state_dict().items()})
    bar = progress_bar(range(steps), desc="fine-tune", unit="step")
    for step in bar:
        reg, _, kp = state_loss(encoder, heads, norm, train, rng.integers(0, len(train.targets), batch), rng,
                                pre.jitter)
        opt.zero_grad()
        (reg + pre.keypoint_weight * kp).backward()
        opt.step()
        sched.step()
        if (step + 1) % 250 == 0:
            v = validation_mse(encoder, heads, norm, [val])
            if v < best[0]:
                best = (v, step + 1, {k: t.clone() for k, t in encoder.state_dict().items()})
            bar.set_postfix(state_mse=f"{float(reg.detach()):.3f}", val=f"{v:.3f}", best=f"{best[0]:.3f}@{best[1]}")
    encoder.load_state_dict(best[2])
    encoder.eval()
    return best[1], best[0]


def show(label: str, errs: dict) -> None:
    cells = [f"{name}: {med:.1f} / {p90:.1f}" + (f" (near {near:.1f})" if near is not None else "")
             for name, (med, p90, near, _) in errs.items()]
    print(f"{label}: " + "; ".join(cells), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--task", default="plug-charger")
    ap.add_argument("--episodes", type=int, default=600)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="runs/ft-encoder/plug-charger")
    args = ap.parse_args()
    encoder = load_pretrained_encoder(SHIPPED_ENCODER)
    size = encoder.config.image_size
    bar = progress_bar(total=args.episodes + 6 + 15, desc="frames", unit="ep")
    train = corpus(args.task, args.episodes, READOUT_SEED, size, bar)
    val = corpus(args.task, 6, VAL_SEED, size, bar)
    test = probe_corpus(args.task, 15, TEST_SEED, size)
    bar.close()
    print(f"{len(train.targets)} training frames, {len(val.targets)} held-out check frames, "
          f"{len(test.targets)} test frames", flush=True)
    show("shipped encoder, read-out refitted", fit_and_score(encoder, args.task, train, test)[1])
    step, v = finetune(encoder, train, val, args.steps, args.lr, args.batch, args.seed)
    readout, errs = fit_and_score(encoder, args.task, train, test)
    show(f"fine-tuned (kept step {step}, held-out {v:.3f})", errs)
    out = Path(args.out)
    save_pretrained(encoder, out, {"encoder": dataclasses.asdict(encoder.config), "finetuned_from": str(SHIPPED_ENCODER),
                                   "finetune": vars(args), "best_step": step, "best_val_mse": v})
    saved = load_pretrained_encoder(out)
    recipe = readout_recipe(saved, args.task, preset("default").policy)
    print(f"saved {out} and its read-out {save_readout(readout, readout_path(out, args.task), recipe)}")


if __name__ == "__main__":
    main()
