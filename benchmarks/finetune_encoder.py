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

``--policy-dir DIR`` adds the frames a vision policy brings about itself (RESULTS §24.4's untested lead): its
decisions over ``--policy-trials`` episodes from reset seed ``--policy-seed`` (apart from the evaluation's), each
labelled by the sim's state and keypoints as an expert frame is, repeated ``--policy-weight`` times in the
training frames; the read-out is still fitted on the expert frames alone (the recipe an SFT looks for).

Session 25, 21:08, registered before its first run: ``--policy-dir`` the `default` preset's plug-charger SFT start
(seed 0 on the 10 seed-0 demos, 7/50; `make run`'s), 50 of its episodes from seed 500,000, x 3, 3,000 steps; then
benchmarks/learning/oracle_sft.py ``--features readout --encoder OUT`` at seeds 0-2: at least 12.7 of 50 (the
shipped encoder's 9.7 + 3), wrong at or below 10.7; the expert frames' charger to socket held out at most 1.8 mm.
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
from rapolicy_ray.envs import PROPRIO_DIM, TASKS, make_env  # noqa: E402
from rapolicy_ray.envs.cameras import camera_models  # noqa: E402
from rapolicy_ray.envs.chunking import play_episode  # noqa: E402
from rapolicy_ray.policy.config import PretrainConfig, preset  # noqa: E402
from rapolicy_ray.policy.policy import Policy, evaluation_latent, with_readout  # noqa: E402
from rapolicy_ray.workflows.evaluate import env_config, one_thread  # noqa: E402
from rapolicy_ray.workflows.pretrain import (SHIPPED_ENCODER, Corpus, PretrainHeads, Standardise,  # noqa: E402
                                             gather_corpus, load_pretrained_encoder, project_keypoints, save_pretrained,
                                             state_loss, validation_mse)
from rapolicy_ray.workflows.readout import (READOUT_SEED, readout_path, readout_recipe,  # noqa: E402
                                            save_readout, task_keypoint_columns)

VAL_SEED = 470_000  #: the stopping rule's episodes: apart from the read-out's, its misaimed ones and the probes'
POLICY_SEED = 500_000  #: a policy's own episodes (readout_on_policy.py's --seed for fitting frames): apart from them


def corpus(task: str, episodes: int, seed: int, image_size: int, bar):
    """Expert frames as the read-out is fitted on (the probes' frames: noise 0 / 0.3 / 0.6, every second frame),
    with the keypoints the pretraining's head is trained on."""
    cfg = dataclasses.replace(PROBE_FRAMES, episodes_per_task=episodes, seed=seed,
                              keypoint_weight=PretrainConfig().keypoint_weight)
    return gather_corpus(task, cfg, image_size, 0, bar)


def policy_corpus(policy_dir: str, trials: int, first_seed: int, bar=None) -> Corpus:
    """The frames at a vision policy's own decisions (``trials`` episodes from reset seed ``first_seed``, acting as
    `rapolicy eval` does), with the sim's state, proprio and keypoints as targets: the corpus of ``gather_corpus``."""
    policy = Policy.load(policy_dir)
    env = make_env(policy.task, env_config(policy))
    wrist, scene, instr, targets, points = [], [], [], [], []

    def act(o):
        wrist.append(o["wrist_rgb"])
        scene.append(o["scene_rgb"])
        instr.append(o["instruction"])
        targets.append(np.concatenate([env.task.privileged_state(env.sim), o["proprio"]]))
        points.append(np.stack([env.sim.pos(b) for b in env.task.keypoint_bodies]))
        return policy.act(o, evaluation_latent(policy, rng))

    with one_thread():
        for seed in range(first_seed, first_seed + trials):
            rng = np.random.default_rng(seed)
            obs, _ = env.reset(seed=seed)
            play_episode(env, obs, act)
            if bar is not None:
                bar.update(1)
    cameras = camera_models(env.sim.model)
    env.close()
    targets = np.stack(targets).astype(np.float32)
    return Corpus(policy.task, np.stack(wrist), np.stack(scene), instr, targets,
                  project_keypoints(cameras, points, targets))


def joined(parts: list[Corpus]) -> Corpus:
    """One corpus of several of the same task's (the keypoints camera by camera)."""
    keypoints = {name: tuple(np.concatenate([p.keypoints[name][i] for p in parts]) for i in (0, 1))
                 for name in parts[0].keypoints}
    return Corpus(parts[0].task, np.concatenate([p.wrist for p in parts]), np.concatenate([p.scene for p in parts]),
                  [i for p in parts for i in p.instructions], np.concatenate([p.targets for p in parts]), keypoints)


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
    ap.add_argument("--policy-dir", help="also train on this vision policy's own decisions' frames")
    ap.add_argument("--policy-trials", type=int, default=50)
    ap.add_argument("--policy-seed", type=int, default=POLICY_SEED)
    ap.add_argument("--policy-weight", type=int, default=3, help="times its frames repeat in the training frames")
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
    frames = train
    if args.policy_dir:
        own = policy_corpus(args.policy_dir, args.policy_trials, args.policy_seed,
                            progress_bar(total=args.policy_trials, desc="policy episodes", unit="ep"))
        print(f"{len(own.targets)} frames of {args.policy_dir}'s own decisions, x {args.policy_weight}", flush=True)
        frames = joined([train] + [own] * args.policy_weight)
    step, v = finetune(encoder, frames, val, args.steps, args.lr, args.batch, args.seed)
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
