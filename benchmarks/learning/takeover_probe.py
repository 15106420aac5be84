"""Does a take-over cost the return anything? A finished run's replay and final critic, read by episode and by chunk.

With the sparse reward (SPEC §2) a chunk that summons the operator is worse than one that does not only if the
rescue costs the episode something: a failure, or time. This probe reads a finished run's replay: per episode,
with and without a take-over, the success share and the length of the successful ones; per chunk of the policy's
own (no operator step), the gap between the chunks after which the operator takes over (``summons_own``) and the
rest, of the Monte-Carlo advantage G - V(s) (what any critic of that return could learn) and of the final critic's
A = min Q'(s, a) - V(s) (what it did learn), each in standard deviations of itself.

    python benchmarks/learning/takeover_probe.py RUN_DIR [--task plug-charger] [--record FILE]

Issue 42: where the G - V gap is near 0 or above it, the return does not see the take-over, and only a cost on it
(variant takeover-cost-own) can make the weights prefer the chunks that do not summon the operator.
"""
from __future__ import annotations

import argparse
import copy
import json
from pathlib import Path

import numpy as np
import torch

from rapolicy_ray.analysis.checkpoints import load, load_state
from rapolicy_ray.method.instruments import monte_carlo_return
from rapolicy_ray.replay.buffer import ReplayBuffer
from rapolicy_ray.replay.takeovers import takeover_marks
from retrain_probe import emit


def episodes(cols: dict[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Per kind of episode (with a take-over, without): how many, the success share, successful ones' mean length."""
    by_id: dict[int, list] = {}
    for eid, length, ok, op in zip(cols["episode_id"], cols["length"], cols["success"], cols["intervened"].any(1)):
        e = by_id.setdefault(int(eid), [int(length), bool(ok), False])
        e[2] |= bool(op)
    out = {}
    for name, flag in (("with_takeover", True), ("without", False)):
        got = [e for e in by_id.values() if e[2] == flag]
        wins = [e[0] for e in got if e[1]]
        out[name] = {"episodes": len(got), "success": float(np.mean([e[1] for e in got])) if got else float("nan"),
                     "length_of_successes": float(np.mean(wins)) if wins else float("nan")}
    return out


def gap(x: np.ndarray, group: np.ndarray, rest: np.ndarray) -> float:
    """Mean of ``x`` on ``group`` less on ``rest``, in standard deviations of ``x`` over both."""
    both = x[group | rest]
    if not group.any() or not rest.any() or both.std() < 1e-12:
        return float("nan")
    return float((x[group].mean() - x[rest].mean()) / both.std())


def chunk_gaps(cols: dict[str, np.ndarray], marks: dict[str, np.ndarray], q_lower: np.ndarray, v: np.ndarray,
               gamma_step: float) -> dict[str, float]:
    """On the policy's own chunks: the G - V and the A gap of those before a take-over against the rest."""
    own = ~cols["intervened"].any(1)
    before, rest = own & marks["summons_own"], own & ~marks["summons_own"]
    g = monte_carlo_return(*(torch.from_numpy(cols[k]) for k in ("step", "length")),
                           torch.from_numpy(cols["success"]).bool(), gamma_step).numpy()
    return {"own_chunks": int(own.sum()), "before_takeover": int(before.sum()),
            "mc_gap": gap(g - v, before, rest), "adv_gap": gap(q_lower - v, before, rest)}


def probe(run_dir: Path, task: str) -> dict:
    loaded = load(run_dir, task)
    target = copy.deepcopy(loaded.critic)
    target.load_state_dict(load_state(loaded.checkpoint)["target"])
    buf = ReplayBuffer.recover(run_dir / "replay")
    st = buf.store
    rows = np.arange(st.base, st.base + st.n)
    cols = st.take(rows)
    marks = takeover_marks(st.cols["intervened"], st.cols["episode_id"], rows - st.base, st.n)
    f, p, a = (torch.from_numpy(cols[k].astype(np.float32)) for k in ("features", "proprio", "actions"))
    with torch.no_grad():
        q, v = target.eval().q_lower(f, p, a).numpy(), loaded.critic.v(f, p).numpy()
    gamma_step = json.loads((run_dir / "train_config.json").read_text())["rollout"]["gamma_step"]
    return {"run": str(run_dir), "episodes": episodes(cols), **chunk_gaps(cols, marks, q, v, gamma_step)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a finished run (its replay/ and ray_results/ checkpoints)")
    ap.add_argument("--task", default="plug-charger")
    ap.add_argument("--record", help="also write the result (JSON) to this file")
    args = ap.parse_args()
    emit(probe(args.run_dir, args.task), args.record)


if __name__ == "__main__":
    main()
