"""Pretraining of the vision encoder: the analogue of a VLM pretrained on broad data.

A corpus of frames from all five scenes, gathered by scripted experts at
several noise levels over many randomised seeds, and a regression of each
frame's privileged object state and gripper state from the encoder's
features (one linear head per task), plus a classifier of the instruction
(which trains the attention pooling over MiniLM tokens to tell the prompts
apart). The encoder is frozen from then on and reused by every task.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..core.progress import bar as progress_bar
from ..envs import PROPRIO_DIM, TASKS, EnvConfig, make_env
from ..envs.cameras import camera_models, project, to_grid
from ..experts import make_expert
from ..policy.config import EncoderConfig, PretrainConfig, PolicyConfig, encoder_config
from ..policy.encoder import VisionLanguageEncoder
from ..policy.language import PromptBank
from ..policy.policy import load_encoder, read_json, save_encoder
from ..policy.state_features import HAND, geometry_of, hand_frame_positions


@dataclass
class Corpus:
    """Frames and targets of one task. wrist/scene (N, S, S, 3) uint8; targets (N, D) float32."""

    task: str
    wrist: np.ndarray
    scene: np.ndarray
    instructions: list[str]
    targets: np.ndarray
    #: With a keypoint head: camera -> (where (N, K, 2) in image coordinates, x right, y down, -1..1 at the edges;
    #: in view (N, K)) of the task's ``keypoint_bodies``; else None.
    keypoints: dict[str, tuple[np.ndarray, np.ndarray]] | None = None


#: The soft-argmax channel each keypoint body is placed on (the same channel in both cameras, one per body across
#: the five scenes: a body's channel means that body in every scene that has it).
KEYPOINT_CHANNELS = {b: i for i, b in enumerate(dict.fromkeys(b for t in TASKS.values() for b in t.keypoint_bodies))}


def gather_corpus(task: str, cfg: PretrainConfig, image_size: int, task_index: int, progress=None) -> Corpus:
    env = make_env(task, EnvConfig(image_size=image_size))
    expert = make_expert(env, seed=cfg.seed + task_index)
    wrist, scene, instr, targets = [], [], [], []
    cameras = camera_models(env.sim.model) if cfg.keypoint_weight > 0 else {}
    points = []  # with a keypoint head: (K, 3) world positions of the task's keypoint bodies per kept frame
    try:
        for ep in range(cfg.episodes_per_task):
            seed = cfg.seed + 10_000 * task_index + ep
            expert.noise = cfg.noises[ep % len(cfg.noises)]
            obs, info = env.reset(seed=seed, options={"prompt": ep % len(env.task.prompts)})
            expert.reset(seed)
            misaim(expert, cfg, seed)
            t = 0
            while True:
                near = cfg.near_goal_m > 0 and goal_distance(task, info["privileged"]) < cfg.near_goal_m
                if t % (cfg.near_goal_stride if near else cfg.frame_stride) == 0:
                    obs = obs if t == 0 else env.observe()
                    wrist.append(obs["wrist_rgb"])
                    scene.append(obs["scene_rgb"])
                    instr.append(obs["instruction"])
                    targets.append(np.concatenate([info["privileged"], obs["proprio"]]))
                    if cameras:
                        points.append(np.stack([env.sim.pos(b) for b in env.task.keypoint_bodies]))
                # Rendering is most of a step's cost: only the kept frames are rendered (the expert reads the sim).
                _, term, trunc, info = env.advance(expert.act())
                t += 1
                if term or trunc:
                    break
            if progress is not None:
                progress.update(1)
    finally:
        env.close()
    targets = np.stack(targets).astype(np.float32)
    keypoints = project_keypoints(cameras, points, targets) if cameras else None
    return Corpus(task, np.stack(wrist), np.stack(scene), instr, targets, keypoints)


def project_keypoints(cameras: dict, points: list[np.ndarray], targets: np.ndarray) -> dict:
    """Camera -> (image coordinates, in view) of each frame's keypoint bodies ``points`` (K, 3), posed by the
    proprio that ends each row of ``targets``: a corpus's keypoints."""
    out = {}
    for name, camera in cameras.items():
        xy, seen = project(camera, np.stack(points), targets[:, -PROPRIO_DIM:])
        out[name] = (xy.astype(np.float32), seen)
    return out


def misaim(expert, cfg: PretrainConfig, seed: int) -> None:
    """With probability ``cfg.misaim_share`` (a draw of the episode's own seed), aim ``expert``'s placement off
    (``PickPlaceExpert.misaim``; experts without a placement are left alone)."""
    rng = np.random.default_rng((seed, 7))  # apart from the reset's and the expert's streams
    if cfg.misaim_share <= 0 or not hasattr(expert, "misaim") or rng.random() >= cfg.misaim_share:
        return
    angle, r = rng.uniform(0, 2 * np.pi), rng.uniform(*cfg.misaim_xy)
    expert.misaim((r * np.cos(angle), r * np.sin(angle)), rng.uniform(-cfg.misaim_yaw, cfg.misaim_yaw),
                  cfg.misaim_steps)


def goal_distance(task: str, state: np.ndarray) -> float:
    """The smallest xy distance (m) of an object to its goal in the privileged ``state`` (the task's
    object-to-goal pairs of the goal-relative geometry, state_features.GEOMETRY)."""
    pairs = [(a, b) for a, b, _ in geometry_of(task).positions if a != HAND]
    return float(min(np.linalg.norm(state[b:b + 2] - state[a:a + 2]) for a, b in pairs))


def with_hand_frame(c: Corpus) -> Corpus:
    """``c`` with the task's goal-relative positions in the hand's frame regressed too (before the proprio, which
    stays last: the heads read it as an input)."""
    state, proprio = c.targets[:, :-PROPRIO_DIM], c.targets[:, -PROPRIO_DIM:]
    return replace(c, targets=np.c_[state, hand_frame_positions(c.task, state, proprio), proprio].astype(np.float32))


class PretrainHeads(nn.Module):
    """Per task, a linear regression of the state from the features and the proprio; the prompt classifier.

    The proprio (the gripper's exact pose) is an input, as it is the policy's: the features need to carry
    where the objects are relative to the gripper, which the wrist camera sees from close by, not the
    gripper's own place in the room, which the policy already knows exactly.
    """

    def __init__(self, feature_dim: int, language_dim: int, target_dims: dict[str, int], n_prompts: int):
        super().__init__()
        self.regress = nn.ModuleDict({t.replace("-", "_"): nn.Linear(feature_dim + PROPRIO_DIM, d)
                                      for t, d in target_dims.items()})
        self.classify = nn.Linear(language_dim, n_prompts)


class Standardise:
    """Each task's targets (privileged state + proprio) in units of their corpus std."""

    def __init__(self, corpora: list[Corpus]):
        self.stats = {c.task: (c.targets.mean(0), c.targets.std(0) + 1e-3) for c in corpora}

    def __call__(self, task: str, targets: np.ndarray) -> torch.Tensor:
        mean, std = self.stats[task]
        return torch.from_numpy((targets - mean) / std)


def jitter(images: np.ndarray, amount: float, rng: np.random.Generator) -> torch.Tensor:
    """uint8 (B, S, S, 3) with each image's brightness and contrast scaled by 1 +- amount (still uint8);
    amount 0: the images as they are (``rng`` unused)."""
    if amount <= 0:
        return torch.from_numpy(images)
    x = torch.from_numpy(images).float()
    b = len(images)
    gain = torch.from_numpy(rng.uniform(1 - amount, 1 + amount, (b, 1, 1, 1)).astype(np.float32))
    shift = torch.from_numpy(rng.uniform(-amount, amount, (b, 1, 1, 1)).astype(np.float32)) * 127.5
    mean = x.mean((1, 2, 3), keepdim=True)
    return ((x - mean) * gain + mean + shift).clamp(0, 255).round().to(torch.uint8)


def state_loss(encoder, heads, norm: Standardise, c: Corpus, idx: np.ndarray, rng=None, amount: float = 0.0):
    """(normalised regression MSE, prompt cross-entropy, keypoint error in squared pixels (0 without a keypoint
    head)) of frames ``idx`` of corpus ``c``."""
    p_idx = encoder.prompts.index([c.instructions[i] for i in idx])
    feats, keypoints = encoder.forward_with_keypoints(jitter(c.wrist[idx], amount, rng),
                                                      jitter(c.scene[idx], amount, rng), p_idx)
    target = norm(c.task, c.targets[idx])
    proprio = target[:, -PROPRIO_DIM:]
    pred = heads.regress[c.task.replace("-", "_")](torch.cat([feats, proprio], 1))
    lang = feats[:, -encoder.config.language_dim:]
    kp = keypoint_loss(keypoints, c, idx, encoder.config) if c.keypoints else torch.zeros(())
    return ((pred - target) ** 2).mean(), nn.functional.cross_entropy(heads.classify(lang), p_idx), kp


def keypoint_offsets(keypoints: dict[str, torch.Tensor], c: Corpus, idx: np.ndarray,
                     cfg: EncoderConfig) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
    """Camera -> (each keypoint body's channel minus where the camera sees it, in pixels (N, K, 2); in view (N, K)),
    for frames ``idx`` of corpus ``c`` (the task's ``keypoint_bodies``, in order)."""
    grid = cfg.image_size // int(np.prod(cfg.conv_strides))
    channels = torch.tensor([KEYPOINT_CHANNELS[b] for b in TASKS[c.task].keypoint_bodies])
    return {name: ((keypoints[name][:, channels] - torch.from_numpy(to_grid(xy[idx], grid))) * (cfg.image_size / 2),
                   torch.from_numpy(seen[idx]))
            for name, (xy, seen) in c.keypoints.items()}


def keypoint_loss(keypoints: dict[str, torch.Tensor], c: Corpus, idx: np.ndarray, cfg: EncoderConfig) -> torch.Tensor:
    """Mean squared pixel error of each keypoint body's channel against where the cameras see it, over the bodies
    in view (notebook §1.2 (k): placed to a fifth of a pixel, read to 1.8 mm)."""
    total, count = torch.zeros(()), 0.0
    for err, seen in keypoint_offsets(keypoints, c, idx, cfg).values():
        mask = seen.float()
        total = total + ((err ** 2).sum(-1) * mask).sum()
        count += float(mask.sum())
    return total / max(count, 1.0)


def validation_mse(encoder, heads, norm: Standardise, corpora: list[Corpus]) -> float:
    """Mean over tasks of the held-out normalised regression MSE (no jitter, no gradient)."""
    encoder.eval()
    per_task = []
    with torch.no_grad():
        for c in corpora:
            n = len(c.targets)
            chunks = [np.arange(i, min(i + 256, n)) for i in range(0, n, 256)]
            per_task.append(sum(float(state_loss(encoder, heads, norm, c, idx)[0]) * len(idx) for idx in chunks) / n)
    encoder.train()
    return float(np.mean(per_task))


def pretrain_encoder(out, enc_cfg: EncoderConfig, cfg: PretrainConfig, *, progress: bool = True,
                     log=print) -> dict:
    """Gather the corpus, train, save ``encoder.json`` + ``encoder.safetensors`` in ``out``.

    Training keeps the weights of the step whose held-out validation error (frames of other seeds) is
    lowest: the stopping rule that keeps a long run from fitting its own frames.
    """
    torch.manual_seed(cfg.seed)
    prompts = [p for cls in TASKS.values() for p in cls.prompts]
    from ..policy.language import token_embeddings

    encoder = VisionLanguageEncoder(enc_cfg, PromptBank(token_embeddings(prompts)))
    corpora, val = gather_corpora(cfg, enc_cfg.image_size, progress)
    if cfg.hand_frame:
        corpora, val = [with_hand_frame(c) for c in corpora], [with_hand_frame(c) for c in val]
    norm = Standardise(corpora)
    heads = PretrainHeads(encoder.feature_dim, enc_cfg.language_dim,
                          {c.task: c.targets.shape[1] for c in corpora}, len(prompts))
    params = list(encoder.parameters()) + list(heads.parameters())
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=1e-4)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(cfg.steps, 1))
    rng = np.random.default_rng(cfg.seed)
    history, kp_history, val_history, best = [], [], [], (float("inf"), -1, None)
    bar = progress_bar(range(cfg.steps), desc="encoder pretrain", unit="step", enabled=progress)
    for step in bar:
        per_task = cfg.batch_size // len(corpora) + 1
        losses = [state_loss(encoder, heads, norm, c, rng.integers(0, len(c.targets), per_task), rng, cfg.jitter)
                  for c in corpora]
        loss_reg, loss_cls, loss_kp = (sum(part) / len(corpora) for part in zip(*losses))
        opt.zero_grad()
        (loss_reg + loss_cls + cfg.keypoint_weight * loss_kp).backward()
        opt.step()
        sched.step()
        history.append(float(loss_reg.detach()))
        kp_history.append(float(loss_kp.detach()))
        if val and ((step + 1) % cfg.val_every == 0 or step + 1 == cfg.steps):
            v = validation_mse(encoder, heads, norm, val)
            val_history.append((step + 1, v))
            if v < best[0]:
                best = (v, step + 1, {k: t.clone() for k, t in encoder.state_dict().items()})
        if step % 50 == 0:
            bar.set_postfix(state_mse=f"{history[-1]:.3f}", best_val_mse=f"{best[0]:.3f}",
                            prompt_ce=f"{float(loss_cls.detach()):.3f}")
    bar.close()
    if best[2] is not None:
        encoder.load_state_dict(best[2])
    summary = {"encoder": asdict(enc_cfg), "pretrain": asdict(cfg),
               "frames": int(sum(len(c.targets) for c in corpora)),
               "val_frames": int(sum(len(c.targets) for c in val)),
               "state_mse_first": history[0] if history else None,
               "state_mse_last": float(np.mean(history[-20:])) if history else None,
               "val_mse": val_history, "best_step": best[1], "best_val_mse": best[0] if val else None,
               "keypoint_px2_last": float(np.mean(kp_history[-20:])) if cfg.keypoint_weight > 0 and kp_history
               else None}
    save_pretrained(encoder, out, summary)
    log(f"encoder pretrained on {summary['frames']} frames: normalised state MSE "
        f"{summary['state_mse_first']:.3f} -> {summary['state_mse_last']:.3f}"
        + (f", held-out {best[0]:.3f} (kept step {best[1]})" if val else "") + f"; saved to {out}")
    return summary


def gather_corpora(cfg: PretrainConfig, image_size: int, progress: bool) -> tuple[list[Corpus], list[Corpus]]:
    """The training corpus of every task, and its held-out validation frames (seeds 5,000 on)."""
    n_val = max(cfg.val_episodes, 0)
    bar = progress_bar(total=(cfg.episodes_per_task + n_val) * len(TASKS), desc="encoder corpus", unit="ep",
                       enabled=progress)
    corpora = [gather_corpus(t, cfg, image_size, i, bar) for i, t in enumerate(TASKS)]
    val_cfg = replace(cfg, episodes_per_task=n_val, seed=cfg.seed + 5_000)
    val = [gather_corpus(t, val_cfg, image_size, i, bar) for i, t in enumerate(TASKS)] if n_val else []
    bar.close()
    return corpora, val


def save_pretrained(encoder: VisionLanguageEncoder, out, summary: dict) -> Path:
    """``encoder.safetensors`` and ``encoder.json`` (config, prompts, corpus, checksum of the weights)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = dict(summary, prompts=save_encoder(encoder, out / "encoder.safetensors"))
    summary["sha256"] = sha256(out / "encoder.safetensors")
    (out / "encoder.json").write_text(json.dumps(summary, indent=2))
    return out


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def rebuild_hint(enc_cfg: EncoderConfig, directory) -> str:
    """The command that makes an encoder of this config (the named preset that has it, if any)."""
    from ..policy.config import PRESETS

    name = next((n for n, p in PRESETS.items() if p.policy.encoder == enc_cfg), "default")
    return f"rapolicy pretrain-encoder --preset {name} --out {directory}"


def load_pretrained_encoder(directory) -> VisionLanguageEncoder:
    """An encoder saved by ``pretrain_encoder``; a corrupt, replaced or mismatched file is refused, named."""
    d = Path(directory)
    meta = read_json(d / "encoder.json", what="pretrained encoder (run `rapolicy pretrain-encoder`)")
    config = PolicyConfig(encoder=encoder_config(meta["encoder"]))
    weights = d / "encoder.safetensors"
    hint = f"rebuild it with `{rebuild_hint(config.encoder, d)}`"
    if not weights.exists():
        raise FileNotFoundError(f"{d} has encoder.json but no encoder.safetensors; {hint}")
    if meta.get("sha256") not in (None, sha256(weights)):
        raise ValueError(f"{weights} does not match the checksum recorded in {d / 'encoder.json'} "
                         f"(corrupt, truncated or replaced); {hint}")
    try:
        encoder = load_encoder(weights, config, meta["prompts"])
    except (ValueError, KeyError, OSError) as e:  # read_tensors turns safetensors' own error into ValueError
        raise ValueError(f"{weights} cannot be read as the encoder its encoder.json describes ({e}); {hint}") from e
    # Where it came from: the read-outs its directory keeps are keyed by these weights (workflows/readout.py).
    encoder.directory, encoder.sha256 = d, meta.get("sha256") or sha256(weights)
    return encoder


#: The pretrained encoder that ships with the package (docs/ENCODER.md is its model card).
SHIPPED_ENCODER = Path(__file__).resolve().parent.parent / "policy" / "encoders" / "default"


def shipped_encoder(enc_cfg: EncoderConfig) -> Path | None:
    """The shipped encoder's directory when it was pretrained with ``enc_cfg``; None otherwise."""
    meta_path = SHIPPED_ENCODER / "encoder.json"
    if not meta_path.exists():
        return None
    return SHIPPED_ENCODER if encoder_config(json.loads(meta_path.read_text())["encoder"]) == enc_cfg else None


__all__ = ["pretrain_encoder", "load_pretrained_encoder", "shipped_encoder", "gather_corpus", "PROPRIO_DIM"]
