"""Supervised fine-tuning of the actor on demonstrations, encoder frozen."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyarrow as pa
import torch

from ..core.progress import bar as progress_bar
from ..data.demos import column_numpy
from ..method.flow_matching import flow_matching_loss
from ..policy.config import SFTConfig
from ..policy.policy import Policy


@dataclass
class ChunkDataset:
    """One sample per demo step t: features (N, F), proprio (N, P), the chunk a_{t:t+H} (N, H, A).

    Past an episode's end the chunk repeats the last executed action (the
    robot holds still once the task is done).
    """

    features: np.ndarray
    proprio: np.ndarray
    actions: np.ndarray

    def __len__(self) -> int:
        return len(self.actions)


def chunks_of(actions: np.ndarray, episode: np.ndarray, horizon: int) -> np.ndarray:
    """(N, A) step actions, (N,) episode ids -> (N, H, A) chunks starting at each step."""
    out = np.empty((len(actions), horizon, actions.shape[1]), np.float32)
    for ep in np.unique(episode):
        rows = np.flatnonzero(episode == ep)
        a = actions[rows]
        padded = np.concatenate([a, np.repeat(a[-1:], horizon - 1, axis=0)])
        for i in range(len(rows)):
            out[rows[i]] = padded[i:i + horizon]
    return out


def encode_demo_frames(table: pa.Table, policy: Policy) -> np.ndarray:
    """Every demo step's observation through the frozen encoder: (N, F) float32."""
    if policy.config.encoder.kind == "state":
        return policy.encoder.features(column_numpy(table, "state"), column_numpy(table, "proprio"))
    if "wrist_rgb" not in table.column_names:
        raise ValueError("these demos were recorded without frames (--no-images); the vision encoder "
                         "needs them: record with --image-size "
                         f"{policy.config.encoder.image_size}")
    features = policy.encoder.encode_arrays(column_numpy(table, "wrist_rgb"), column_numpy(table, "scene_rgb"),
                                            table.column("instruction").to_pylist(), column_numpy(table, "proprio"))
    return np.asarray(features, np.float32)


def demo_dataset(table: pa.Table, policy: Policy, stride: int = 1) -> ChunkDataset:
    """Encode every demo frame once with the frozen encoder and cut the chunks, one at every ``stride``-th step of
    each episode (``SFTConfig.chunk_stride``)."""
    features = encode_demo_frames(table, policy)
    actions = column_numpy(table, "action").astype(np.float32)
    episode = column_numpy(table, "episode_id")
    keep = np.zeros(len(episode), bool)
    for ep in np.unique(episode):
        keep[np.flatnonzero(episode == ep)[::stride]] = True
    return ChunkDataset(features.astype(np.float32)[keep], column_numpy(table, "proprio").astype(np.float32)[keep],
                        chunks_of(actions, episode, policy.chunk_len)[keep])


def train_sft(policy: Policy, data: ChunkDataset, cfg: SFTConfig, progress: bool = True) -> list[float]:
    """Flow-matching SFT of the actor; returns the loss per step."""
    if len(data) == 0:
        raise ValueError("no demonstration chunks to train on")
    gen = torch.Generator().manual_seed(cfg.seed)
    feats, prop, acts = (torch.from_numpy(x) for x in (data.features, data.proprio, data.actions))
    policy.actor.set_normalization(feats, prop)
    if cfg.steps == 0:  # a start from scratch (HIL-SERL): the demos only set the input statistics
        return []
    if not hasattr(policy.actor, "predict_chunk"):
        raise ValueError(f"SFT fits a flow actor by flow matching; this policy's actor is "
                         f"{type(policy.actor).__name__}, which starts from scratch: set SFT steps to 0 "
                         "(TrainConfig.start_sft_steps=0, as --variant hil-serl does)")
    opt = torch.optim.AdamW(policy.trainable_parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.steps)
    policy.actor.train()
    losses = []
    bar = progress_bar(range(cfg.steps), desc="sft", unit="step", enabled=progress)
    for step in bar:
        idx = torch.randint(0, len(data), (min(cfg.batch_size, len(data)),), generator=gen)
        loss = flow_matching_loss(policy.actor, feats[idx], prop[idx], acts[idx], generator=gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if step % 50 == 0:
            bar.set_postfix(loss=f"{np.mean(losses[-50:]):.4f}")
    policy.actor.eval()
    return losses


def one_step_error(policy: Policy, data: ChunkDataset, seed: int = 0) -> float:
    """Mean squared error of one-step samples F(s, z) against the demo chunks."""
    rng = np.random.default_rng(seed)
    z = rng.standard_normal(data.actions.shape).astype(np.float32)
    pred = policy.sample(data.features, data.proprio, z, steps=1)
    return float(((pred - data.actions) ** 2).mean())
