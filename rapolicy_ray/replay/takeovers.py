"""Which recorded chunks summon the operator: the signal of an intervention-as-cost variant (RLIF, Luo et al.
2024; issue 42), derived from the stored per-step take-over masks when a batch is sampled, so every replay, one
recorded before the variant existed too, has it. Pure numpy over a column store's rows."""

from __future__ import annotations

import numpy as np


def _begins_inside(mask: np.ndarray) -> np.ndarray:
    """(B,) bool: a take-over begins after a chunk's first step (a step the policy acted, then the operator)."""
    return (mask[:, 1:] & ~mask[:, :-1]).any(1)


def _next_row(episode_id: np.ndarray, i: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The rows after ``i`` (clipped to the store's ``n`` rows) and whether each is its episode's next decision
    (an episode's rows are contiguous in the store)."""
    j = np.minimum(i + 1, n - 1)
    return j, (i + 1 < n) & (episode_id[j] == episode_id[i])


def _summons(intervened: np.ndarray, episode_id: np.ndarray, i: np.ndarray, n: int) -> np.ndarray:
    """(B,) bool for store rows ``i``: the operator takes over inside the chunk, after a step the policy acted, or
    at the first step of the episode's next decision (from this chunk's end state). A take-over that goes on from
    the chunk before, or a hand-back, is not one."""
    cur = intervened[i]
    j, same = _next_row(episode_id, i, n)
    return _begins_inside(cur) | (same & intervened[j, 0] & ~cur[:, -1])


def takeover_marks(intervened: np.ndarray, episode_id: np.ndarray, rows: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """For store rows ``rows`` of columns holding ``n`` rows: ``summons`` (the chunk summons the operator),
    ``summons_soon`` (it or the episode's next chunk does: the critic's instrument of issue 42) and
    ``summons_own`` (a chunk the policy chose wholly, no operator step in it, after which the next chunk's take-over
    begins, at its first step or inside it: the policy's last decision before the operator came in)."""
    now = _summons(intervened, episode_id, rows, n)
    j, same = _next_row(episode_id, rows, n)
    nxt = intervened[j]
    own = ~intervened[rows].any(1)
    return {"summons": now, "summons_soon": now | (same & _summons(intervened, episode_id, j, n)),
            "summons_own": own & same & (nxt[:, 0] | _begins_inside(nxt))}
