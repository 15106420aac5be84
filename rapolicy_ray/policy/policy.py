"""The policy the rest of the framework sees, and its checkpoints.

``VLAPolicy`` is the seam where a large VLA plugs in (docs/POLICY.md maps
π0.5 onto it); ``Policy`` is the small one built here: a frozen encoder and a
flow actor. Checkpoints are a directory of safetensors files plus a JSON of the
config; loading never unpickles.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, Protocol

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from ..core.paths import read_json_file
from ..core.spaces import ACTION_DIM, PROPRIO_DIM
from ..core.wire import tensors_of
from .actor import FlowActor
from .expo import ExpoActor
from .gaussian import GaussianActor
from .config import PolicyConfig
from .encoder import StateEncoder, VisionLanguageEncoder, freeze
from .language import PromptBank
from .readout import ReadoutEncoder, StateReadout

FORMAT = "rapolicy-policy"
FORMAT_VERSION = 1


class VLAPolicy(Protocol):
    """What rollout, evaluation and the learner call on a policy, whatever its size: all of it.

    ``actor`` is the ``torch.nn.Module`` online learning updates; the learner
    calls it as the objectives of ``objectives/`` need (``FlowActor``'s
    interface: ``forward(features, proprio, z, steps)``, ``predict_chunk``,
    ``sample``, ``obs_mean`` / ``obs_std`` and ``config.input_clip`` for the
    critic's input standardisation). ``load(directory, task=None)``, a
    classmethod, makes one from its checkpoint (``--policy-class MODULE:CLASS``).
    """

    feature_dim: int
    chunk_len: int
    action_dim: int
    #: Side of the square camera images ``encode`` reads; None: it reads the state only (nothing is rendered).
    camera_size: int | None
    actor: torch.nn.Module

    def encode(self, observations: list[dict]) -> np.ndarray:
        """Frozen prefix: observations -> (B, feature_dim) features (cached in replay)."""

    def sample(self, features: np.ndarray, proprio: np.ndarray, z: np.ndarray, steps: int | None = None) -> np.ndarray:
        """Action expert: K Euler steps from the given latent z (B, H, A) -> (B, H, A)."""

    def act(self, obs: dict, z: np.ndarray, steps: int | None = None) -> np.ndarray:
        """One observation, one latent (H, A) -> the noise-free chunk (H, A) (evaluation)."""

    def trainable_parameters(self) -> Iterable[torch.nn.Parameter]:
        """The parameters SFT and online learning update (the actor's, never the encoder's)."""

    def actor_state_dict(self) -> dict[str, torch.Tensor]:
        """The actor's weights, as the learner publishes them."""

    def load_actor_state_dict(self, state: dict) -> None:
        """Weights from the object store (numpy arrays, read-only views)."""

    def save(self, directory) -> Path:
        """A checkpoint that ``load`` reads back."""


class Policy:
    """Frozen encoder + flow actor for one task (or the five-task setting)."""

    def __init__(self, encoder, actor: FlowActor, task: str, config: PolicyConfig, state_dim: int = 0):
        self.encoder = freeze(encoder)
        self.actor = actor
        self.task, self.config, self.state_dim = task, config, state_dim
        self.feature_dim = encoder.feature_dim
        self.chunk_len, self.action_dim = actor.chunk_len, actor.action_dim

    @classmethod
    def build(cls, task: str, chunk_len: int, config: PolicyConfig, encoder=None, state_dim: int = 0,
              seed: int = 0) -> "Policy":
        torch.manual_seed(seed)
        if encoder is None:
            encoder = (StateEncoder(state_dim, task, config.encoder.relative_scale) if config.encoder.kind == "state"
                       else VisionLanguageEncoder(config.encoder))
        if config.state_readout is not None and not isinstance(encoder, ReadoutEncoder):
            encoder = with_readout(encoder, task, state_dim, config)  # unfitted: zeros until fit
        dims = (encoder.feature_dim, PROPRIO_DIM, config.actor.chunk_len or chunk_len, ACTION_DIM, config.actor)
        if config.actor.kind == "expo":
            if config.selector is None:
                raise ValueError("an expo actor needs PolicyConfig.selector, the critic it selects chunks with")
            actor = ExpoActor(*dims, config.selector)
        else:
            actor = (GaussianActor if config.actor.kind == "gaussian" else FlowActor)(*dims)
        return cls(encoder, actor, task, config, state_dim)

    # -- the VLAPolicy interface --------------------------------------------
    def encode(self, observations: list[dict]) -> np.ndarray:
        return self.encoder.encode(observations)

    def sample(self, features, proprio, z, steps: int | None = None) -> np.ndarray:
        with torch.no_grad():
            out = self.actor.sample(torch.as_tensor(features, dtype=torch.float32),
                                    torch.as_tensor(proprio, dtype=torch.float32),
                                    torch.as_tensor(z, dtype=torch.float32), steps)
        return out.numpy()

    def act(self, obs: dict, z: np.ndarray, steps: int | None = None) -> np.ndarray:
        """One observation, one latent (H, A) -> the noise-free chunk (H, A)."""
        f = self.encode([obs])
        return self.sample(f, obs["proprio"][None], z[None], steps)[0]

    @property
    def camera_size(self) -> int | None:
        return None if self.config.encoder.kind == "state" else self.config.encoder.image_size

    def trainable_parameters(self):
        return self.actor.parameters()

    def actor_state_dict(self) -> dict[str, torch.Tensor]:
        return self.actor.state_dict()

    def load_actor_state_dict(self, state: dict) -> None:
        # load_state_dict copies into the actor's tensors: the store's read-only views are only read (no copy first).
        self.actor.load_state_dict(tensors_of(state))

    # -- checkpoints ----------------------------------------------------------
    def save(self, directory) -> Path:
        d = Path(directory)
        d.mkdir(parents=True, exist_ok=True)
        save_file({k: v.contiguous() for k, v in self.actor.state_dict().items()}, str(d / "actor.safetensors"))
        meta = {"format": FORMAT, "version": FORMAT_VERSION, "task": self.task, "chunk_len": self.chunk_len,
                "action_dim": self.action_dim, "proprio_dim": PROPRIO_DIM, "state_dim": self.state_dim,
                "policy": self.config.to_dict()}
        if self.config.encoder.kind == "vision":
            meta["prompts"] = save_encoder(self.encoder, d / "encoder.safetensors")
        (d / "config.json").write_text(json.dumps(meta, indent=2))
        return d

    @classmethod
    def load(cls, directory, task: str | None = None) -> "Policy":
        d = Path(directory)
        meta = read_json(d / "config.json", what="policy checkpoint")
        if meta.get("format") != FORMAT or meta.get("version") != FORMAT_VERSION:
            raise ValueError(f"{d} is not a rapolicy policy checkpoint of version {FORMAT_VERSION} "
                             f"(format {meta.get('format')!r}, version {meta.get('version')!r})")
        if task is not None and meta["task"] != task:
            raise ValueError(f"checkpoint {d} is for task {meta['task']!r}, not {task!r}; "
                             f"pass a checkpoint trained on {task!r}")
        config = PolicyConfig.from_dict(meta["policy"])
        encoder = None
        if config.encoder.kind == "vision":
            encoder = load_encoder(d / "encoder.safetensors", config, meta["prompts"], meta["task"], meta["state_dim"])
        policy = cls.build(meta["task"], meta["chunk_len"], config, encoder=encoder, state_dim=meta["state_dim"])
        load_checked(policy.actor, d / "actor.safetensors")
        return policy


def with_readout(encoder, task: str, state_dim: int, config: PolicyConfig,
                 columns: tuple[int, ...] = ()) -> ReadoutEncoder:
    """``encoder`` with an (unfitted) ``StateReadout`` of ``task``'s state as ``config`` asks."""
    if not state_dim:
        raise ValueError(f"a state read-out needs the task's state size; got state_dim={state_dim} for {task!r}")
    readout = StateReadout(encoder.feature_dim, state_dim, task, config.state_readout, columns)
    return ReadoutEncoder(encoder, readout, config.readout_only)


def read_json(path: Path, what: str) -> dict:
    if not path.exists():
        raise FileNotFoundError(f"{path.parent} is not a {what}: {path.name} is missing")
    return read_json_file(path, f"the {what} is damaged: save it again, or restore it from a copy")


def save_encoder(encoder: VisionLanguageEncoder, path) -> list[str]:
    """Weights and the prompt bank's token embeddings; returns the prompt order."""
    tensors = {f"net.{k}": v.contiguous() for k, v in encoder.state_dict().items()}
    tensors.update({f"prompt_bank.{k}": v for k, v in encoder.prompts.state_dict().items()})
    save_file(tensors, str(path))
    return list(encoder.prompts.prompts)


def read_tensors(path) -> dict[str, torch.Tensor]:
    """A safetensors file's tensors; a truncated or foreign file raises ValueError naming it."""
    try:
        return load_file(str(path))
    except SafetensorError as e:
        raise ValueError(f"{path} is not a readable safetensors file ({e})") from None


def load_encoder(path, config: PolicyConfig, prompts: list[str], task: str = "", state_dim: int = 0):
    """The frozen encoder of a checkpoint (with its state read-out where the config has one)."""
    tensors = read_tensors(path)
    bank = PromptBank.from_state(prompts, {k.split(".", 1)[1]: v for k, v in tensors.items()
                                           if k.startswith("prompt_bank.")})
    encoder = VisionLanguageEncoder(config.encoder, bank)
    if config.state_readout is not None:
        columns = tensors.get("net.readout.columns", torch.zeros(0, dtype=torch.long))
        encoder = with_readout(encoder, task, state_dim, config, tuple(columns.tolist()))
    check_and_load(encoder, {k[4:]: v for k, v in tensors.items() if k.startswith("net.")}, path)
    return encoder


def load_checked(module: torch.nn.Module, path) -> None:
    check_and_load(module, read_tensors(path), path)


def check_and_load(module: torch.nn.Module, tensors: dict[str, torch.Tensor], path) -> None:
    """Load ``tensors`` into ``module``; any missing, unexpected or mis-shaped tensor raises, named."""
    expected = module.state_dict()
    missing = sorted(set(expected) - set(tensors))
    unexpected = sorted(set(tensors) - set(expected))
    shapes = [f"{k}: checkpoint {tuple(tensors[k].shape)} vs config {tuple(v.shape)}"
              for k, v in expected.items() if k in tensors and tensors[k].shape != v.shape]
    if missing or unexpected or shapes:
        parts = []
        if shapes:
            parts.append("shape mismatch: " + "; ".join(shapes[:8]) + (" ..." if len(shapes) > 8 else ""))
        if missing:
            parts.append("missing: " + ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else ""))
        if unexpected:
            parts.append("unexpected: " + ", ".join(unexpected[:8]) + (" ..." if len(unexpected) > 8 else ""))
        raise ValueError(f"checkpoint {path} does not match the config ({' | '.join(parts)}); "
                         "load it with the config it was trained with")
    module.load_state_dict(tensors)


def expected_chunk_len(policy, task_chunk_len: int) -> int:
    """The chunk length ``policy`` must make on a task of H = ``task_chunk_len``: H, unless its actor chose its own
    (``ActorConfig.chunk_len``: HIL-SERL acts one step at a time on any task)."""
    actor = getattr(getattr(policy, "config", None), "actor", None)
    return getattr(actor, "chunk_len", None) or task_chunk_len


def evaluation_latent(policy, rng: np.random.Generator) -> np.ndarray:
    """z of a noise-free evaluation decision, (H, A): N(0, I) draws (the flow policy's own sample), scaled by the
    actor's ``eval_latent_scale`` (0 for a Gaussian policy: its mean action, as HIL-SERL evaluates)."""
    z = rng.standard_normal((policy.chunk_len, policy.action_dim)).astype(np.float32)
    scale = getattr(getattr(policy, "actor", None), "eval_latent_scale", 1.0)
    return z if scale == 1.0 else (z * np.float32(scale))

