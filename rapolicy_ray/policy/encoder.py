"""The frozen encoder ("the VLM"): (wrist_rgb, scene_rgb, instruction) -> one feature vector.

Two small CNNs (one per camera) are pretrained on a broad corpus of simulated
frames to predict privileged object and gripper state (``rapolicy
pretrain-encoder``), then frozen; their outputs and the attention-pooled
instruction are concatenated. Features are what replay caches (float16).

``StateEncoder`` has the same interface over the privileged state, for fast
tests and debugging.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch
from torch import nn

from ..core.spaces import PROPRIO_DIM
from .config import EncoderConfig
from .language import AttentionPool, PromptBank
from .state_features import feature_dim, state_features


class Encoder(Protocol):
    """What the rest of the framework needs from an encoder."""

    feature_dim: int

    def encode(self, observations: list[dict]) -> np.ndarray:
        """Observations (env dicts) -> (B, feature_dim) float32 features."""


class CameraCNN(nn.Module):
    """3x3 convolutions, then a spatial soft-argmax (where things are) and a linear head."""

    def __init__(self, channels: tuple[int, ...], out_dim: int, strides: tuple[int, ...] | None = None):
        super().__init__()
        layers, c_in = [], 3
        for c, stride in zip(channels, strides or (2,) * len(channels)):
            layers += [nn.Conv2d(c_in, c, 3, stride=stride, padding=1), nn.GroupNorm(min(8, c), c), nn.SiLU()]
            c_in = c
        self.convs = nn.Sequential(*layers)
        # Keypoints (x, y per channel) + pooled appearance per channel.
        self.head = nn.Sequential(nn.Linear(3 * c_in, out_dim), nn.LayerNorm(out_dim))

    def forward(self, img: torch.Tensor) -> torch.Tensor:
        """img (B, S, S, 3) uint8 -> (B, out_dim)."""
        return self.head(torch.cat(self.keypoints(img), dim=1))

    def forward_with_keypoints(self, img: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(the features (B, out_dim), each channel's soft-argmax x, y (B, C, 2)): what a keypoint head trains."""
        kx, ky, mean = self.keypoints(img)
        return self.head(torch.cat([kx, ky, mean], dim=1)), torch.stack([kx, ky], -1)

    def keypoints(self, img: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """img (B, S, S, 3) uint8 -> each channel's soft-argmax x and y (-1..1 over the map's cell centres, x right,
        y down) and its mean activation, (B, C) each."""
        x = img.permute(0, 3, 1, 2).float() / 127.5 - 1.0
        f = self.convs(x)
        b, c, h, w = f.shape
        attn = f.flatten(2).softmax(-1).view(b, c, h, w)
        ys = torch.linspace(-1, 1, h, device=f.device)
        xs = torch.linspace(-1, 1, w, device=f.device)
        return (attn.sum(2) * xs).sum(-1), (attn.sum(3) * ys).sum(-1), f.mean((2, 3))


class VisionLanguageEncoder(nn.Module):
    def __init__(self, config: EncoderConfig, prompts: PromptBank | None = None):
        super().__init__()
        self.config = config
        self.prompts = prompts or PromptBank()
        cnn = (config.channels, config.camera_dim, config.conv_strides)
        self.wrist = CameraCNN(*cnn)
        self.scene = CameraCNN(*cnn) if config.separate_cameras else self.wrist
        self.camera_embed = nn.Parameter(torch.zeros(2, config.camera_dim), requires_grad=not config.separate_cameras)
        self.language = AttentionPool(config.language_dim)
        self.feature_dim = 2 * config.camera_dim + 4 * config.keypoint_features + config.language_dim

    def forward(self, wrist: torch.Tensor, scene: torch.Tensor, prompt_idx: torch.Tensor) -> torch.Tensor:
        """[wrist features, scene features, wrist keypoints, scene keypoints, instruction features] (B, feature_dim)."""
        return self.forward_with_keypoints(wrist, scene, prompt_idx)[0]

    def forward_with_keypoints(self, wrist: torch.Tensor, scene: torch.Tensor,
                               prompt_idx: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """(``forward``'s features, {camera: (B, C, 2) each channel's soft-argmax x, y}): what a keypoint head
        trains."""
        fw, kw = self.wrist.forward_with_keypoints(wrist)
        fs, ks = self.scene.forward_with_keypoints(scene)
        fl = self.language(self.prompts.tokens[prompt_idx], self.prompts.mask[prompt_idx])
        # The keypoint head's channels as they are: read through the linear head and its LayerNorm, the charger
        # is 3.8 mm from where it is against the socket; read off them, 1.8 mm (notebook §1.2 (k)).
        k = self.config.keypoint_features
        points = [kw[:, :k].flatten(1), ks[:, :k].flatten(1)]
        feats = torch.cat([fw + self.camera_embed[0], fs + self.camera_embed[1], *points, fl], dim=1)
        return feats, {"wrist": kw, "scene": ks}

    def keypoint_columns(self, channels: list[int]) -> list[int]:
        """Where ``forward`` puts the x, y of keypoint ``channels`` among the features: wrist, then scene."""
        d, k = 2 * self.config.camera_dim, self.config.keypoint_features
        if any(not 0 <= ch < k for ch in channels):
            raise ValueError(f"keypoint channels {channels} are not among this encoder's features (it carries "
                             f"{k}: EncoderConfig.keypoint_features)")
        return [d + camera * 2 * k + 2 * ch + j for camera in (0, 1) for ch in channels for j in (0, 1)]

    def encode(self, observations: list[dict]) -> np.ndarray:
        wrist = torch.from_numpy(np.stack([o["wrist_rgb"] for o in observations]))
        scene = torch.from_numpy(np.stack([o["scene_rgb"] for o in observations]))
        idx = self.prompts.index([o["instruction"] for o in observations])
        self._check_size(wrist)
        with torch.no_grad():
            return self(wrist, scene, idx).numpy()

    def encode_arrays(self, wrist: np.ndarray, scene: np.ndarray, instructions: list[str],
                      proprio: np.ndarray | None = None, batch: int = 256) -> np.ndarray:
        """Frames (N, S, S, 3) uint8 -> (N, feature_dim), in batches (demo and corpus encoding); the proprio is
        not read (a ``ReadoutEncoder`` reads it)."""
        self._check_size(torch.as_tensor(np.array(wrist[:1])))
        idx = self.prompts.index(list(instructions))
        out = []
        with torch.no_grad():
            for i in range(0, len(wrist), batch):
                # np.array copies: memory-mapped Arrow frames are read-only.
                w, s = torch.from_numpy(np.array(wrist[i:i + batch])), torch.from_numpy(np.array(scene[i:i + batch]))
                out.append(self(w, s, idx[i:i + batch]).numpy())
        return np.concatenate(out) if out else np.zeros((0, self.feature_dim), np.float32)

    def _check_size(self, img: torch.Tensor) -> None:
        s = self.config.image_size
        if tuple(img.shape[1:]) != (s, s, 3):
            raise ValueError(f"encoder expects {s}x{s}x3 camera images, got {tuple(img.shape[1:])}; "
                             f"run the env with EnvConfig(image_size={s})")


class StateEncoder(nn.Module):
    """The privileged state as features (no rendering), with the task's goal-relative geometry appended when
    ``relative_scale`` is set (``state_features``): the state preset's fixed "encoder"."""

    def __init__(self, state_dim: int, task: str = "", relative_scale: float | None = None):
        super().__init__()
        self.task, self.relative_scale = task, relative_scale
        self.feature_dim = feature_dim(task, relative_scale, state_dim, PROPRIO_DIM)

    def features(self, state: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        """(N, state_dim) privileged states and (N, proprio) -> (N, feature_dim)."""
        return state_features(self.task, self.relative_scale, state, proprio)

    def encode(self, observations: list[dict]) -> np.ndarray:
        return self.features(np.stack([np.asarray(o["state"], np.float32) for o in observations]),
                             np.stack([np.asarray(o["proprio"], np.float32) for o in observations]))


def freeze(module: nn.Module) -> nn.Module:
    """Frozen from here on: eval mode, no parameter takes gradients."""
    module.eval()
    for p in module.parameters():
        p.requires_grad_(False)
    return module
