"""Which recorded chunks summon the operator: the signal of an intervention-as-cost variant (RLIF, Luo et al.
2024; issue 42), derived from the stored per-step take-over masks when a batch is sampled, so every replay, one
recorded before the variant existed too, has it. Pure numpy over a column store's rows."""

from __future__ import annotations

import numpy as np


def _summons(intervened: np.ndarray, episode_id: np.ndarray, i: np.ndarray, n: int) -> np.ndarray:
    """(B,) bool for store rows ``i`` (``n`` rows held): the operator takes over inside the chunk, after a step
    the policy acted, or at the first step of the episode's next decision (from this chunk's end state). A
    take-over that goes on from the chunk before, or a hand-back, is not one."""
    cur = intervened[i]
    inside = (cur[:, 1:] & ~cur[:, :-1]).any(1)
    j = np.minimum(i + 1, n - 1)
    same = (i + 1 < n) & (episode_id[j] == episode_id[i])
    return inside | (same & intervened[j, 0] & ~cur[:, -1])


def takeover_marks(intervened: np.ndarray, episode_id: np.ndarray, rows: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """For store rows ``rows`` of columns holding ``n`` rows: ``summons`` (the chunk summons the operator),
    ``summons_soon`` (it or the episode's next chunk does: the critic's instrument of issue 42) and
    ``summons_own`` (a chunk the policy chose wholly, no operator step in it, after which the next chunk's take-over
    begins, at its first step or inside it: the policy's last decision before the operator came in)."""
    now = _summons(intervened, episode_id, rows, n)
    j = np.minimum(rows + 1, n - 1)
    same = (rows + 1 < n) & (episode_id[j] == episode_id[rows])
    own = ~intervened[rows].any(1)
    nxt = intervened[j]
    begins_next = nxt[:, 0] | (nxt[:, 1:] & ~nxt[:, :-1]).any(1)
    return {"summons": now, "summons_soon": now | (same & _summons(intervened, episode_id, j, n)),
            "summons_own": own & same & begins_next}
