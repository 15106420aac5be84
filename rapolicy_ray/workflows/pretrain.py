"""Pretraining of the vision encoder: the analogue of a VLM pretrained on broad data.

A corpus of frames from all five scenes, gathered by scripted experts at
several noise levels over many randomised seeds, and a regression of each
frame's privileged object state and gripper state from the encoder's
features (one linear head per task), plus a classifier of the instruction
(which trains the attention pooling over MiniLM tokens to tell the prompts
apart). The encoder is frozen from then on and reused by every task.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from ..core.progress import bar as progress_bar
from ..envs import PROPRIO_DIM, TASKS, EnvConfig, make_env
from ..experts import make_expert
from ..policy.config import EncoderConfig, PretrainConfig, PolicyConfig
from ..policy.encoder import VisionLanguageEncoder
from ..policy.language import PromptBank
from ..policy.policy import load_encoder, read_json, save_encoder


@dataclass
class Corpus:
    """Frames and targets of one task. wrist/scene (N, S, S, 3) uint8; targets (N, D) float32."""

    task: str
    wrist: np.ndarray
    scene: np.ndarray
    instructions: list[str]
    targets: np.ndarray


def gather_corpus(task: str, cfg: PretrainConfig, image_size: int, task_index: int, progress=None) -> Corpus:
    env = make_env(task, EnvConfig(image_size=image_size))
    expert = make_expert(env, seed=cfg.seed + task_index)
    wrist, scene, instr, targets = [], [], [], []
    try:
        for ep in range(cfg.episodes_per_task):
            seed = cfg.seed + 10_000 * task_index + ep
            expert.noise = cfg.noises[ep % len(cfg.noises)]
            obs, info = env.reset(seed=seed, options={"prompt": ep % len(env.task.prompts)})
            expert.reset(seed)
            t = 0
            while True:
                if t % cfg.frame_stride == 0:
                    wrist.append(obs["wrist_rgb"])
                    scene.append(obs["scene_rgb"])
                    instr.append(obs["instruction"])
                    targets.append(np.concatenate([info["privileged"], obs["proprio"]]))
                obs, _, term, trunc, info = env.step(expert.act())
                t += 1
                if term or trunc:
                    break
            if progress is not None:
                progress.update(1)
    finally:
        env.close()
    return Corpus(task, np.stack(wrist), np.stack(scene), instr, np.stack(targets).astype(np.float32))


class PretrainHeads(nn.Module):
    """One linear regression head per task, and the prompt classifier."""

    def __init__(self, feature_dim: int, language_dim: int, target_dims: dict[str, int], n_prompts: int):
        super().__init__()
        self.regress = nn.ModuleDict({t.replace("-", "_"): nn.Linear(feature_dim, d) for t, d in target_dims.items()})
        self.classify = nn.Linear(language_dim, n_prompts)


def pretrain_encoder(out, enc_cfg: EncoderConfig, cfg: PretrainConfig, *, progress: bool = True,
                     log=print) -> dict:
    """Gather the corpus, train, save ``encoder.json`` + ``encoder.safetensors`` in ``out``."""
    torch.manual_seed(cfg.seed)
    prompts = [p for cls in TASKS.values() for p in cls.prompts]
    from ..policy.language import token_embeddings

    encoder = VisionLanguageEncoder(enc_cfg, PromptBank(token_embeddings(prompts)))
    bar = progress_bar(total=cfg.episodes_per_task * len(TASKS), desc="encoder corpus", unit="ep", enabled=progress)
    corpora = [gather_corpus(t, cfg, enc_cfg.image_size, i, bar) for i, t in enumerate(TASKS)]
    bar.close()
    stats = {c.task: (c.targets.mean(0), c.targets.std(0) + 1e-3) for c in corpora}
    heads = PretrainHeads(encoder.feature_dim, enc_cfg.language_dim,
                          {c.task: c.targets.shape[1] for c in corpora}, len(prompts))
    opt = torch.optim.AdamW(list(encoder.parameters()) + list(heads.parameters()), lr=cfg.lr, weight_decay=1e-4)
    rng = np.random.default_rng(cfg.seed)
    history = []
    bar = progress_bar(range(cfg.steps), desc="encoder pretrain", unit="step", enabled=progress)
    for step in bar:
        loss_reg, loss_cls = 0.0, 0.0
        for c in corpora:
            idx = rng.integers(0, len(c.targets), cfg.batch_size // len(corpora) + 1)
            p_idx = encoder.prompts.index([c.instructions[i] for i in idx])
            feats = encoder(torch.from_numpy(c.wrist[idx]), torch.from_numpy(c.scene[idx]), p_idx)
            mean, std = stats[c.task]
            target = torch.from_numpy((c.targets[idx] - mean) / std)
            loss_reg = loss_reg + ((heads.regress[c.task.replace("-", "_")](feats) - target) ** 2).mean()
            lang = feats[:, -enc_cfg.language_dim:]
            loss_cls = loss_cls + nn.functional.cross_entropy(heads.classify(lang), p_idx)
        loss = (loss_reg + loss_cls) / len(corpora)
        opt.zero_grad()
        loss.backward()
        opt.step()
        history.append(float(loss_reg.detach()) / len(corpora))
        if step % 50 == 0:
            bar.set_postfix(state_mse=f"{history[-1]:.3f}", prompt_ce=f"{float(loss_cls.detach()) / len(corpora):.3f}")
    bar.close()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    saved_prompts = save_encoder(encoder, out / "encoder.safetensors")
    summary = {"encoder": asdict(enc_cfg), "pretrain": asdict(cfg), "prompts": saved_prompts,
               "frames": int(sum(len(c.targets) for c in corpora)),
               "state_mse_first": history[0], "state_mse_last": float(np.mean(history[-20:]))}
    (out / "encoder.json").write_text(json.dumps(summary, indent=2))
    log(f"encoder pretrained on {summary['frames']} frames: normalised state MSE "
        f"{summary['state_mse_first']:.3f} -> {summary['state_mse_last']:.3f}; saved to {out}")
    return summary


def load_pretrained_encoder(directory) -> VisionLanguageEncoder:
    """An encoder saved by ``pretrain_encoder``."""
    d = Path(directory)
    meta = read_json(d / "encoder.json", what="pretrained encoder (run `rapolicy pretrain-encoder`)")
    enc = dict(meta["encoder"])
    enc["channels"] = tuple(enc["channels"])
    config = PolicyConfig(encoder=EncoderConfig(**enc))
    return load_encoder(d / "encoder.safetensors", config, meta["prompts"])


__all__ = ["pretrain_encoder", "load_pretrained_encoder", "gather_corpus", "PROPRIO_DIM"]
