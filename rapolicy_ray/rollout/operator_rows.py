"""Demo-buffer rows cut at the operator's steps, not only at the policy's decisions (issue 43, docs/DEPARTURES.md).

SPEC §2 records one transition per executed chunk, so an operator's rescue
of n steps gives the demo buffer about n / H rows, each starting where the
policy happened to decide. The expert's own demos teach the actor from
every step they hold (SFT cuts a chunk at every step): cut at the
decisions' stride instead, the same demos teach a 512 x 3 actor 18.7 of 50
against 46.0 (notebook issue-43-session-34, D1). With
``RolloutConfig.operator_stride`` = s, the rollout also keeps a row at
every s-th control step the operator acted that is not a decision's start:
the observation there, the next H executed actions (whoever acted them:
the operator's mask says), their discounted return, ``done`` if the episode
terminated inside them, and the observation H steps on (the episode's last
past its end), as ``workflows.offline`` cuts an expert demo. The operator
drew no latent: each row gets a z drawn from N(0, I), as an offline demo's
chunk does, and ``policy_version`` is ``OPERATOR_ROWS_VERSION``, so the
replay keeps the rows in its demo buffer only: the online buffer holds one
row per decision as SPEC §2 has it, the critic's online half unchanged. They
travel as the episode's ``operator_rows`` and are stored as an episode of
their own right after it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..replay.schema import OPERATOR_ROWS_VERSION, Episode


@dataclass
class StepLog:
    """Every control step of one episode: the observation before it (``obs[t]``; ``obs[T]`` after the last), the
    executed action, its reward, whether the operator acted it, and whether the episode terminated."""

    obs: list[dict]
    actions: list[np.ndarray] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    intervened: list[bool] = field(default_factory=list)
    terminated: bool = False

    def step(self, action, reward, terminated, truncated, intervened, obs, info) -> None:
        """``execute_chunk``'s ``on_step``."""
        self.actions.append(np.asarray(action, np.float32))
        self.rewards.append(float(reward))
        self.intervened.append(bool(intervened))
        self.obs.append(obs)
        self.terminated = self.terminated or bool(terminated)


def operator_starts(intervened: np.ndarray, chunk_len: int, stride: int) -> np.ndarray:
    """The control steps a row starts at: every ``stride``-th step the operator acted, less the decisions' starts
    (multiples of H: every chunk but an episode's last runs all its H steps), which have their row already."""
    k = np.flatnonzero(intervened)
    return k[(k % chunk_len != 0) & (k % stride == 0)]


def operator_rows(log: StepLog, encode: Callable[[list[dict]], np.ndarray], chunk_len: int, gamma_step: float,
                  stride: int, rng: np.random.Generator) -> Episode | None:
    """The rows at the operator's steps of a finished episode (None where it has none); the caller sets the
    episode's scalars (task, robot, success, length, seed)."""
    mask = np.asarray(log.intervened, bool)
    starts = operator_starts(mask, chunk_len, stride)
    if len(starts) == 0:
        return None
    h, n = chunk_len, len(mask)
    window = starts[:, None] + np.arange(h)          # (R, H) control steps of each row's chunk
    actions = np.asarray(log.actions, np.float32)
    # Past the episode's end a chunk repeats its last executed action (workflows.offline's padding).
    chunks = actions[np.minimum(window, n - 1)]
    inside = window < n
    rewards = np.where(inside, np.asarray(log.rewards, np.float32)[np.minimum(window, n - 1)], 0.0)
    returns = (rewards * gamma_step ** np.arange(h)).sum(1)   # R_t of SPEC §2 over the executed steps
    nxt = np.minimum(starts + h, n)
    feats = encode([log.obs[i] for i in np.concatenate([starts, nxt])])
    proprio = np.stack([log.obs[i]["proprio"] for i in np.concatenate([starts, nxt])]).astype(np.float32)
    r = len(starts)
    return Episode(features=feats[:r], proprio=proprio[:r], actions=chunks,
                   latents=rng.standard_normal(chunks.shape).astype(np.float32),
                   chunk_return=returns.astype(np.float32), done=log.terminated & (starts + h >= n),
                   next_features=feats[r:], next_proprio=proprio[r:],
                   intervened=mask[np.minimum(window, n - 1)] & inside,
                   policy_version=np.full(r, OPERATOR_ROWS_VERSION, np.int64), step=starts.astype(np.int32))
