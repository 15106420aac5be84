"""Offline demonstrations as replay episodes: the buffers' initialisation where an experiment asks (SPEC §2).

A recorded demo (rapolicy_ray.data.demos: one row per control step) becomes
one transition per H-step chunk, exactly as rollout records its own (or, with
``stride`` < H, a chunk at every ``stride``-th step, overlapping, as SFT cuts
them: ``TrainConfig.offline_chunk_stride``): the
frozen encoder's features of the decision's observation, the H executed
actions (the last action repeated past the end, as rollout keeps the
proposed ones), the discounted chunk return, ``done`` when the episode
terminated inside the chunk. Demos have no latent: each chunk gets a z_t
drawn from N(0, I) with a fixed seed, so the stored-latent actor loss treats
the chunk as what the policy should map that z to (a one-step flow sample).
``policy_version`` is -1, the mark of an offline episode: the replay keeps
all such rows in its demo buffer, outside the top-20 fastest set.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa

from ..data.demos import column_numpy, read_demos
from ..policy.policy import Policy
from ..replay.schema import OFFLINE_VERSION, Episode
from .sft import encode_demo_frames

def demo_episodes(table: pa.Table, policy: Policy, gamma_step: float = 0.99, seed: int = 0,
                  stride: int | None = None) -> list[Episode]:
    """The episodes of a demo table (``read_demos``) as replay episodes, in episode order; a chunk starts at
    every ``stride``-th step (None: the chunk length, one transition per executed chunk)."""
    stride = policy.chunk_len if stride is None else stride
    if stride < 1:
        raise ValueError(f"the offline chunk stride must be a positive number of steps, got {stride}")
    features = encode_demo_frames(table, policy).astype(np.float16)
    cols = {name: column_numpy(table, name) for name in ("episode_id", "proprio", "action", "reward", "terminated",
                                                         "prompt", "seed", "success")}
    rng = np.random.default_rng(seed)
    out = []
    for eid in np.unique(cols["episode_id"]):
        rows = np.flatnonzero(cols["episode_id"] == eid)
        out.append(_episode({k: v[rows] for k, v in cols.items()}, features[rows], policy.chunk_len, gamma_step, rng,
                            stride))
    return out


def _episode(c: dict[str, np.ndarray], feats: np.ndarray, h: int, gamma_step: float,
             rng: np.random.Generator, stride: int) -> Episode:
    n = len(feats)
    starts = np.arange(0, n, stride)
    actions = c["action"].astype(np.float32)
    padded = np.concatenate([actions, np.repeat(actions[-1:], h, axis=0)])
    chunks = np.stack([padded[t:t + h] for t in starts])
    discount = gamma_step ** np.arange(h)
    rewards = np.concatenate([c["reward"].astype(np.float32), np.zeros(h, np.float32)])
    returns = np.array([(rewards[t:t + h] * discount).sum() for t in starts], np.float32)
    done = np.array([bool(c["terminated"][t:t + h].any()) for t in starts])
    # The observation after the last action is not recorded; the last chunk's next state is the
    # last one recorded, which only matters if the demo did not terminate (its bootstrap is masked otherwise).
    nxt = np.minimum(starts + h, n - 1)
    proprio = c["proprio"].astype(np.float32)
    return Episode(features=feats[starts], proprio=proprio[starts], actions=chunks,
                   latents=rng.standard_normal(chunks.shape).astype(np.float32), chunk_return=returns, done=done,
                   next_features=feats[nxt], next_proprio=proprio[nxt], intervened=np.zeros(chunks.shape[:2], bool),
                   policy_version=np.full(len(starts), OFFLINE_VERSION, np.int64),
                   step=starts.astype(np.int32), task_id=int(c["prompt"][0]), success=bool(c["success"][0]),
                   length=n, seed=int(c["seed"][0]))


def sft_demo_dir(checkpoint) -> Path:
    """The demonstrations an SFT checkpoint was trained on (``<sft run>/sft.json`` beside ``<sft run>/policy``)."""
    meta = Path(checkpoint).resolve().parent / "sft.json"
    if not meta.exists():
        raise FileNotFoundError(f"offline_demos needs the SFT start's demonstrations, but {meta} is missing: start "
                                "from a checkpoint made by `rapolicy sft` (or no checkpoint), or set offline_demos=false")
    return Path(json.loads(meta.read_text())["demos_dir"])


def initial_episodes(checkpoint, policy: Policy, gamma_step: float, seed: int,
                     stride: int | None = None) -> list[Episode]:
    """The SFT start's demonstrations as replay episodes, for ``TrainConfig.offline_demos``."""
    return demo_episodes(read_demos(sft_demo_dir(checkpoint)), policy, gamma_step, seed, stride)
