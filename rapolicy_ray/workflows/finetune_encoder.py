"""The shipped encoder's CNNs fine-tuned on one task's frames (``rapolicy finetune-encoder``; docs/ENCODER.md).

The frozen features read plug-charger's charger to socket to 1.8 mm held out through the `default` preset's read-out
and no read-out of them reads better (notebook §22-23). This trains the encoder itself further for one task: its two
CNNs (the language pooling frozen), as in pretraining (the linear state regression from [features, proprio] in units
of the corpus std, the keypoint head at ``PretrainConfig.keypoint_weight``, its colour jitter), on the frames the
read-out is fitted on (``episodes`` expert episodes from ``READOUT_SEED``, ``PROBE_FRAMES``), keeping the weights of
its best held-out check (``check_episodes`` episodes from ``VAL_SEED``). ``policy_dir`` adds the frames a vision
policy brings about itself (notebook §24.4, §25.3): its decisions over ``policy_trials`` episodes from
``policy_seed``, each labelled by the sim's state and keypoints as an expert frame is, ``policy_weight`` times over.

The `default` preset's read-out is then fitted anew on the expert frames alone and saved with the encoder
(``readouts/TASK``, under the recipe an SFT looks for), so `rapolicy sft --encoder OUT` and `rapolicy train
--encoder OUT` use both. The held-out millimetres are benchmarks/encoder_error.py's to measure
(``python benchmarks/encoder_error.py OUT --kept-readouts --task TASK``, the shipped encoder's beside it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch

from ..core.paths import check_directory
from ..core.progress import bar as progress_bar
from ..envs import PROPRIO_DIM, TASKS, make_env, resolve_task
from ..envs.cameras import camera_models
from ..envs.chunking import play_episode
from ..policy.config import PolicyConfig, PretrainConfig, preset
from ..policy.policy import Policy, evaluation_latent, with_readout
from ..policy.readout import StateReadout
from .evaluate import env_config, one_thread
from .pretrain import (SHIPPED_ENCODER, Corpus, PretrainHeads, Standardise, gather_corpus, load_pretrained_encoder,
                       project_keypoints, save_pretrained, state_loss, validation_mse)
from .readout import PROBE_FRAMES, READOUT_SEED, readout_path, readout_recipe, save_readout, task_keypoint_columns

#: Reset seeds of the held-out check's episodes: apart from the read-out's (400,000+), its misaimed ones (450,000+)
#: and benchmarks/encoder_error.py's probes (200,000+, 300,000+), so the kept step is not chosen on a scored frame.
VAL_SEED = 470_000
#: Reset seeds of a policy's own episodes (benchmarks/learning/readout_on_policy.py's --seed for frames to fit on):
#: apart from the expert frames' and the evaluation's (1,000,000+), so no evaluation episode is trained on.
POLICY_SEED = 500_000


@dataclass(frozen=True)
class FinetuneConfig:
    """What ``finetune_encoder`` runs; the defaults are the run behind RESULTS §5's fine-tuned cell (notebook
    §25.3; docs/DEPARTURES.md)."""

    episodes: int = 600  #: expert episodes of the read-out's seeds: the training frames and the read-out's
    steps: int = 3000
    lr: float = 3e-4
    batch: int = 64
    seed: int = 0  #: the heads' initialisation, the batches and the jitter
    check_episodes: int = 6  #: the held-out check's episodes (seeds VAL_SEED+)
    check_every: int = 250  #: steps between held-out checks (and one at the last step)
    policy_dir: str | None = None  #: a vision policy whose own decisions' frames join the training frames
    policy_trials: int = 50
    policy_seed: int = POLICY_SEED
    policy_weight: int = 3  #: times its frames repeat in the training frames


def readout_config(episodes: int) -> PolicyConfig:
    """The `default` preset's read-out recipe on ``episodes`` expert episodes (and no misaimed ones): what the kept
    read-out is fitted by, so that an SFT of that recipe loads it and any other fits its own."""
    return replace(preset("default").policy, readout_episodes=episodes, readout_misaim_episodes=0)


def check_out(out) -> Path:
    """``out`` as a directory the encoder can be written to, checked before minutes of frames are gathered."""
    if Path(out).resolve() == SHIPPED_ENCODER:
        raise ValueError(f"--out {out} is the encoder shipped with the package, which every default SFT reads; "
                         "pick another directory")
    return check_directory(out, "--out")


def load_own_policy(policy_dir, task: str, image_size: int) -> Policy:
    """The vision policy of ``task`` at ``policy_dir`` whose frames the encoder reads; a one-line refusal naming
    the problem and the fix otherwise."""
    d = Path(policy_dir)
    fix = "pass a vision policy checkpoint (`rapolicy sft --preset default --run-dir DIR` writes one to DIR/policy)"
    if not (d / "config.json").exists():
        raise ValueError(f"--policy-dir {d} is not a policy checkpoint (no config.json there); {fix}")
    policy = Policy.load(d, task=task)
    if policy.camera_size is None:
        raise ValueError(f"--policy-dir {d} is a state policy: its decisions bring about no camera frames; {fix}")
    if policy.camera_size != image_size:
        raise ValueError(f"--policy-dir {d} reads {policy.camera_size} px frames, the encoder {image_size} px; "
                         f"{fix} on this encoder")
    return policy


def expert_corpus(task: str, episodes: int, seed: int, image_size: int, bar) -> Corpus:
    """Expert frames as the read-out is fitted on them (``PROBE_FRAMES``), with the keypoints the pretraining's
    keypoint head is trained on."""
    cfg = replace(PROBE_FRAMES, episodes_per_task=episodes, seed=seed, keypoint_weight=PretrainConfig().keypoint_weight)
    return gather_corpus(task, cfg, image_size, 0, bar)


def policy_corpus(policy: Policy, trials: int, first_seed: int, bar=None) -> Corpus:
    """The frames at ``policy``'s own decisions (``trials`` episodes from reset seed ``first_seed``, acting as
    `rapolicy eval` does), with the sim's state, proprio and keypoints as targets: the corpus of ``gather_corpus``."""
    env = make_env(policy.task, env_config(policy))
    wrist, scene, instr, targets, points = [], [], [], [], []

    def act(o):
        # Labelled before acting: the frame is the one the decision is made on.
        wrist.append(o["wrist_rgb"])
        scene.append(o["scene_rgb"])
        instr.append(o["instruction"])
        targets.append(np.concatenate([env.task.privileged_state(env.sim), o["proprio"]]))
        points.append(np.stack([env.sim.pos(b) for b in env.task.keypoint_bodies]))
        return policy.act(o, evaluation_latent(policy, rng))

    try:
        with one_thread():  # as an evaluation acts: the same episodes in any process (evaluate.one_thread)
            for seed in range(first_seed, first_seed + trials):
                rng = np.random.default_rng(seed)
                obs, _ = env.reset(seed=seed)
                play_episode(env, obs, act)
                if bar is not None:
                    bar.update(1)
        cameras = camera_models(env.sim.model)
    finally:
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


def finetune(encoder, train: Corpus, val: Corpus, cfg: FinetuneConfig, progress: bool = True) -> tuple[int, float]:
    """``encoder``'s CNNs trained further on ``train``, left at the step of its best held-out check on ``val``
    (step 0, the encoder as it came, if none is better); returns (that step, its held-out normalised MSE)."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    norm = Standardise([train])
    heads = PretrainHeads(encoder.feature_dim, encoder.config.language_dim, {train.task: train.targets.shape[1]},
                          len(encoder.prompts.prompts))
    # The CNNs only, the language pooling as pretrained: the frames are what the read-out misreads, and without
    # the prompt classifier's loss (one task's prompts) the pooling would only drift.
    params = [*encoder.wrist.parameters(), *encoder.scene.parameters(), *heads.parameters()]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.steps)
    pre = PretrainConfig()  # the pretraining's keypoint weight and jitter
    encoder.train()
    best = (validation_mse(encoder, heads, norm, [val]), 0, {k: t.clone() for k, t in encoder.state_dict().items()})
    bar = progress_bar(range(cfg.steps), desc="fine-tune", unit="step", enabled=progress)
    for step in bar:
        reg, _, kp = state_loss(encoder, heads, norm, train, rng.integers(0, len(train.targets), cfg.batch), rng,
                                pre.jitter)
        opt.zero_grad()
        (reg + pre.keypoint_weight * kp).backward()
        opt.step()
        sched.step()
        if (step + 1) % cfg.check_every == 0 or step + 1 == cfg.steps:
            v = validation_mse(encoder, heads, norm, [val])
            if v < best[0]:
                best = (v, step + 1, {k: t.clone() for k, t in encoder.state_dict().items()})
            bar.set_postfix(state_mse=f"{float(reg.detach()):.3f}", val=f"{v:.3f}", best=f"{best[0]:.3f}@{best[1]}")
    bar.close()
    encoder.load_state_dict(best[2])
    encoder.eval()
    return best[1], best[0]


def fit_readout(encoder, task: str, frames: Corpus, config: PolicyConfig) -> StateReadout:
    """``config``'s read-out of ``task`` fitted on ``frames`` through ``encoder``: the fit of ``fit_state_readout``
    on the frames already gathered (the same episodes; gathering them again would take minutes)."""
    readout = with_readout(encoder, task, TASKS[task].state_dim, config, task_keypoint_columns(encoder, task)).readout
    with torch.no_grad():
        feats = encoder.encode_arrays(frames.wrist, frames.scene, frames.instructions)
    readout.fit(feats, frames.targets[:, -PROPRIO_DIM:], frames.targets[:, :-PROPRIO_DIM], config.readout_ridge)
    return readout


def finetune_encoder(task: str, out, cfg: FinetuneConfig = FinetuneConfig(), *, progress: bool = True,
                     log=print) -> dict:
    """Fine-tune the shipped encoder on ``task``'s frames as ``cfg`` asks; save it and the `default` preset's
    read-out of ``task`` fitted on its features in ``out``. Returns what encoder.json records of the fine-tune."""
    task = resolve_task(task)
    out = check_out(out)
    encoder = load_pretrained_encoder(SHIPPED_ENCODER)
    size = encoder.config.image_size
    policy = None if cfg.policy_dir is None else load_own_policy(cfg.policy_dir, task, size)
    bar = progress_bar(total=cfg.episodes + cfg.check_episodes, desc="frames", unit="ep", enabled=progress)
    train = expert_corpus(task, cfg.episodes, READOUT_SEED, size, bar)
    val = expert_corpus(task, cfg.check_episodes, VAL_SEED, size, bar)
    bar.close()
    log(f"{len(train.targets)} training frames, {len(val.targets)} held-out check frames")
    frames = train
    if policy is not None:
        bar = progress_bar(total=cfg.policy_trials, desc="policy episodes", unit="ep", enabled=progress)
        own = policy_corpus(policy, cfg.policy_trials, cfg.policy_seed, bar)
        bar.close()
        log(f"{len(own.targets)} frames of {cfg.policy_dir}'s own decisions, x {cfg.policy_weight}")
        frames = joined([train] + [own] * cfg.policy_weight)
    step, v = finetune(encoder, frames, val, cfg, progress)
    log(f"fine-tuned: kept step {step}, held-out {v:.3f} (normalised state MSE)")
    # The read-out on the expert frames alone: the recipe an SFT looks for, whatever else the CNNs were trained on.
    config = readout_config(cfg.episodes)
    readout = fit_readout(encoder, task, train, config)
    summary = {"encoder": asdict(encoder.config), "finetuned_from": str(SHIPPED_ENCODER),
               "finetune": {"task": task, "out": str(out), **asdict(cfg)}, "best_step": step, "best_val_mse": v}
    save_pretrained(encoder, out, summary)
    recipe = readout_recipe(load_pretrained_encoder(out), task, config)  # keyed by the saved weights' checksum
    # Another number of episodes is another recipe than the preset's: an SFT told so loads this read-out.
    same = cfg.episodes == preset("default").policy.readout_episodes
    episodes = "" if same else f" --set policy.readout_episodes={cfg.episodes}"
    log(f"saved {out} and its read-out {save_readout(readout, readout_path(out, task), recipe)}; "
        f"use it: rapolicy sft --task {task} --encoder {out}{episodes}")
    return summary
