"""benchmarks/learning/retrain_probe.py, issue 42's measuring stick for the extraction gap: the rows it trains a fresh
actor on are the ones it names (the demo buffer, the operator's chunks, successful episodes, those without a take-over, every row)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from rapolicy_ray.replay.buffer import ReplayBuffer

from tests.test_replay import DIMS, episode

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "learning"))
import retrain_probe  # noqa: E402


def test_the_probe_trains_on_the_rows_it_names():
    buf = ReplayBuffer(DIMS, None, seed=0)
    buf.add_episode(episode(6, seed=1, success=False))
    buf.add_episode(episode(5, intervene=[1, 2], seed=2, success=True))
    buf.add_episode(episode(4, seed=3, success=True))
    base = buf.store.base
    assert retrain_probe.select(buf, "all").tolist() == list(range(base, base + 15))
    assert retrain_probe.select(buf, "operator").tolist() == [base + 7, base + 8]
    assert retrain_probe.select(buf, "success").tolist() == list(range(base + 6, base + 15))
    # The take-over-free successes: all of the third episode, none of the rescued second.
    assert retrain_probe.select(buf, "autonomous").tolist() == list(range(base + 11, base + 15))
    demo = retrain_probe.select(buf, "demo")
    assert demo.tolist() == buf.demo_rows().tolist() and set(demo) >= {base + 7, base + 8}
    data = retrain_probe.dataset(buf, demo)
    assert data.actions.shape == (len(demo), 4, 2) and data.features.dtype == np.float32
    with pytest.raises(ValueError, match="--rows must be demo, success, autonomous, operator or all"):
        retrain_probe.select(buf, "own")
