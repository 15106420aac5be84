"""Execute one action chunk (H control steps, the operator free to take over at any step), and whole episodes of
them."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .env import ManipulationEnv


@dataclass
class ChunkResult:
    """What one decision produced (H = chunk length, A = action dim).

    ``actions`` (H, A) float32: what was executed, operator steps included; steps
    after the episode ended keep the proposed action and are False in ``valid``.
    ``rewards`` (H,) float32, ``valid`` (H,) bool, ``intervened`` (H,) bool.
    """

    actions: np.ndarray
    rewards: np.ndarray
    valid: np.ndarray
    intervened: np.ndarray
    #: Discounted chunk return: sum_k gamma_step^k r_k over executed steps (SPEC §2).
    chunk_return: float
    #: The episode terminated (success or failure) inside the chunk.
    terminated: bool
    #: The time limit ended the episode inside the chunk.
    truncated: bool
    #: Control steps executed.
    n_steps: int
    #: Observation and info after the last executed step.
    obs: dict
    info: dict


def execute_chunk(env: ManipulationEnv, chunk, operator=None, gamma_step: float = 0.99,
                  horizon: int | None = None, on_step=None) -> ChunkResult:
    """Run one decision on ``env``; ``operator`` (see experts.operator.Operator) may override steps.

    ``chunk`` is the proposed (H, A) array, or a closed-loop callable ``step -> action``
    (the scripted expert recording demonstrations), run for ``horizon`` steps. ``on_step(action, reward,
    terminated, truncated, intervened, obs, info)`` after every control step (recording whole episodes:
    every step is observed then, not only the chunk's last).
    """
    a_dim = env.action_space.shape[0]
    if callable(chunk):
        if horizon is None:
            raise ValueError("a closed-loop chunk (callable) needs horizon=H")
        propose, h = chunk, horizon
        actions = np.zeros((h, a_dim), np.float32)
    else:
        arr = np.asarray(chunk, dtype=np.float32)
        if arr.ndim != 2 or arr.shape[1] != a_dim:
            raise ValueError(f"chunk must have shape (H, {a_dim}), got {arr.shape}")
        h = arr.shape[0]
        actions = arr.copy()
        propose = actions.__getitem__
    rewards = np.zeros(h, np.float32)
    valid = np.zeros(h, bool)
    intervened = np.zeros(h, bool)
    if operator is not None:
        operator.begin_decision()
    terminated = truncated = False
    obs = info = None
    ret = 0.0
    # An env that can skip its observation (the sim: rendering) produces only the chunk's last one.
    advance = getattr(env, "advance", None) if on_step is None else None
    for k in range(h):
        proposed = np.asarray(propose(k), dtype=np.float32)
        action, by_operator = operator.act(proposed) if operator is not None else (proposed, False)
        if advance is not None:
            r, terminated, truncated, info = advance(action)
        else:
            obs, r, terminated, truncated, info = env.step(action)
        actions[k] = np.clip(action, -1.0, 1.0)
        rewards[k], valid[k], intervened[k] = r, True, by_operator
        ret += gamma_step ** k * r
        if on_step is not None:
            on_step(actions[k], r, terminated, truncated, by_operator, obs, info)
        if terminated or truncated:
            break
    if advance is not None:
        obs = env.observe()
    return ChunkResult(actions, rewards, valid, intervened, float(ret), bool(terminated), bool(truncated),
                       int(valid.sum()), obs, info)


def decisions(env: ManipulationEnv, obs: dict, act, operator=None, on_step=None,
              horizon: int | None = None) -> Iterator[ChunkResult]:
    """The episode's decisions from ``obs``, each one's result as it ends; the last ended the episode. The one
    episode loop: evaluation, recording, the value figure and the benchmarks all run theirs through it.

    ``act(obs)`` makes each decision just before it runs, so it may also look at the state or change it (the
    value figure's critic and disturbance). It returns an (H, A) chunk, clipped to the action box, or a
    closed-loop callable ``step -> action`` (``closed_loop``), run for ``horizon`` steps (None: the task's H).
    ``operator`` and ``on_step`` are ``execute_chunk``'s.
    """
    while True:
        chunk = act(obs)
        if callable(chunk):
            r = execute_chunk(env, chunk, operator, horizon=horizon or env.task.chunk_len, on_step=on_step)
        else:
            r = execute_chunk(env, np.clip(chunk, -1, 1), operator, on_step=on_step)
        yield r
        if r.terminated or r.truncated:
            return
        obs = r.obs


def play_episode(env: ManipulationEnv, obs: dict, act, operator=None, on_step=None,
                 horizon: int | None = None) -> ChunkResult:
    """``decisions`` run to the episode's end: the last decision's result (its info holds the episode's success
    and length)."""
    for r in decisions(env, obs, act, operator, on_step, horizon):
        pass
    return r


def closed_loop(step_action):
    """``act`` for a controller that decides at every step from the state it sees (the scripted expert:
    ``closed_loop(expert.act)``). Its decisions still last H steps so that an operator's begin where a policy's
    would (``Operator.begin_decision``); without an operator the grouping changes nothing."""
    return lambda obs: lambda k: step_action()
