"""benchmarks/learning/takeover_probe.py, issue 42's reading of what a take-over costs the return: episodes are
split by whether the operator took over, and the policy's own chunks by whether the next one summons the operator."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.takeovers import takeover_marks

from tests.test_replay import DIMS, episode

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "learning"))
import takeover_probe  # noqa: E402


def replay() -> tuple[dict, dict]:
    buf = ReplayBuffer(DIMS, None, seed=0)
    buf.add_episode(episode(4, intervene=[2], success=True, seed=1))  # the operator takes over inside chunk 2
    buf.add_episode(episode(5, success=True, seed=2))
    buf.add_episode(episode(3, success=False, seed=3))
    st = buf.store
    rows = np.arange(st.base, st.base + st.n)
    return st.take(rows), takeover_marks(st.cols["intervened"], st.cols["episode_id"], rows - st.base, st.n)


def test_episodes_are_split_by_whether_the_operator_took_over():
    cols, _ = replay()
    got = takeover_probe.episodes(cols)
    assert got["with_takeover"] == {"episodes": 1, "success": 1.0, "length_of_successes": 16.0}
    assert got["without"] == {"episodes": 2, "success": 0.5, "length_of_successes": 20.0}


def test_the_gaps_are_of_the_policys_chunk_before_a_take_over_against_its_other_chunks():
    cols, marks = replay()
    assert marks["summons_own"].tolist() == [False, True] + [False] * 10  # episode 1's chunk 1, before chunk 2's
    v = np.zeros(12, np.float32)
    q = np.ones(12, np.float32)
    q[1] = -1.0  # the critic puts the chunk before the take-over lower
    got = takeover_probe.chunk_gaps(cols, marks, q, v, gamma_step=0.99)
    assert (got["own_chunks"], got["before_takeover"]) == (11, 1)  # chunk 2 holds the operator's steps: not own
    assert got["adv_gap"] < 0
    # G - V: the chunk before the take-over is of a success; the rest include a failure's chunks (G = 0).
    assert got["mc_gap"] > 0
    assert takeover_probe.gap(q, q > 0, q < 0) == pytest.approx(2.0 / float(q.std()))
    assert np.isnan(takeover_probe.gap(q, np.zeros(12, bool), np.ones(12, bool)))  # no chunk before a take-over
