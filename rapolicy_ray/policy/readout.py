"""A frozen read-out of the task's state from the vision features, and the encoder that appends it.

The 10-demo vision SFT of plug-charger arrives at the socket 8.6 deg off its heading where the frozen features
carry that heading to 2-4 deg (the notebook section 20): a heading spread thinly over 256 CNN features is one
direction among hundreds that 10 demonstrations can fit around. A ridge regression of the task's privileged state
from [features, proprio], fitted once on expert frames apart from every demo and evaluation seed and frozen like
the encoder, puts that direction in front of the actor as the few numbers the state preset reads, with the same
goal-relative geometry (``state_features``). It is a linear map of the frozen features: nothing the actor could not
compute, and nothing privileged at run time (section 21 measures what it does).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..core.spaces import PROPRIO_DIM
from .state_features import feature_dim, state_features


def ridge_fit(x: np.ndarray, y: np.ndarray, ridge: float = 1e-2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closed-form ridge (``ridge`` x rows) of ``y`` on standardised ``x``: (mean, std, weight with the bias last)."""
    mean, std = x.mean(0), x.std(0) + 1e-6
    xs = np.c_[(x - mean) / std, np.ones(len(x))]
    return mean, std, np.linalg.solve(xs.T @ xs + ridge * len(x) * np.eye(xs.shape[1]), xs.T @ y)


def quadratic_terms(q: np.ndarray, pairs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The products q_i q_j (i <= j) of each row of ``q`` (``pairs``: ``np.triu_indices`` of its width, if known)."""
    rows, other = pairs if pairs is not None else np.triu_indices(q.shape[1])
    return q[:, rows] * q[:, other]


class StateReadout(nn.Module):
    """state_hat = (x - mean) / std @ weight + bias, then the task's state features at ``scale``.

    x is [features, proprio] and the squares and products of [features[:, columns], proprio]: with ``columns`` the
    task's keypoint channels, what benchmarks/encoder_error.py's keypoint probe reads (the scene camera's perspective
    is not linear in the pixels: charger to socket 2.7 mm through it, 6.4 mm linearly; notebook §1.1).
    """

    def __init__(self, in_dim: int, state_dim: int, task: str, scale: float, columns: tuple[int, ...] = ()):
        super().__init__()
        self.task, self.scale = task, scale
        q = len(columns) + PROPRIO_DIM if columns else 0
        x_dim = in_dim + PROPRIO_DIM + q * (q + 1) // 2
        self.register_buffer("columns", torch.tensor(columns, dtype=torch.long))
        self._pairs = np.triu_indices(q)  # the (i <= j) products of the quadratic terms
        self.register_buffer("mean", torch.zeros(x_dim))
        self.register_buffer("std", torch.ones(x_dim))
        self.register_buffer("weight", torch.zeros(x_dim, state_dim))
        self.register_buffer("bias", torch.zeros(state_dim))
        self.feature_dim = feature_dim(task, scale, state_dim, PROPRIO_DIM)

    def inputs(self, features: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        x = np.concatenate([features, proprio], axis=1)
        if len(self.columns) == 0:
            return x
        q = np.concatenate([features[:, self.columns.numpy()], proprio], axis=1)
        return np.concatenate([x, quadratic_terms(q, self._pairs)], axis=1)

    @torch.no_grad()
    def fit(self, features: np.ndarray, proprio: np.ndarray, state: np.ndarray, ridge: float = 1e-2) -> None:
        """``ridge_fit`` of ``state`` from ``inputs``."""
        mean, std, w = ridge_fit(self.inputs(features, proprio).astype(np.float64), np.asarray(state, np.float64),
                                 ridge)
        for name, value in (("mean", mean), ("std", std), ("weight", w[:-1]), ("bias", w[-1])):
            getattr(self, name).copy_(torch.from_numpy(value.astype(np.float32)))

    def state(self, features: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        """(N, F) features, (N, P) proprio -> (N, state_dim) the read-out state."""
        x = (self.inputs(features, proprio) - self.mean.numpy()) / self.std.numpy()
        return (x @ self.weight.numpy() + self.bias.numpy()).astype(np.float32)

    def features(self, features: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        return state_features(self.task, self.scale, self.state(features, proprio), proprio)


class ReadoutEncoder(nn.Module):
    """A vision-language encoder whose features end with the ``StateReadout`` of them (both frozen); with
    ``readout_only``, the features are the read-out's alone (``PolicyConfig.readout_only``)."""

    def __init__(self, base: nn.Module, readout: StateReadout, readout_only: bool = False):
        super().__init__()
        self.base, self.readout, self.readout_only = base, readout, readout_only
        self.config, self.prompts = base.config, base.prompts
        self.feature_dim = readout.feature_dim + (0 if readout_only else base.feature_dim)

    def _with_readout(self, features: np.ndarray, proprio: np.ndarray) -> np.ndarray:
        state = self.readout.features(features, proprio)
        return (state if self.readout_only else np.concatenate([features, state], axis=1)).astype(np.float32)

    def encode(self, observations: list[dict]) -> np.ndarray:
        proprio = np.stack([np.asarray(o["proprio"], np.float32) for o in observations])
        return self._with_readout(self.base.encode(observations), proprio)

    def encode_arrays(self, wrist: np.ndarray, scene: np.ndarray, instructions: list[str],
                      proprio: np.ndarray | None = None, batch: int = 256) -> np.ndarray:
        if proprio is None:
            raise ValueError("this policy's encoder appends a state read-out of [features, proprio] "
                             "(PolicyConfig.state_readout): pass the frames' proprio to encode_arrays")
        return self._with_readout(self.base.encode_arrays(wrist, scene, instructions, batch=batch), proprio)
