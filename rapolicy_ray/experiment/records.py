"""The record of a finished run: what the results pages are rendered from, small enough to commit.

A run's directory does not outlive the machine it ran on; its record does
(``benchmarks/learning/records/<experiment>/<cell>.json``): the summary's fields the tables and figures use, one
compact line per episode, and the critic's instruments over the run's last third. ``rapolicy sweep --jobs``
writes one per finished cell; the renderers of benchmarks/learning read them.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: The summary's fields the renderers read.
FIELDS = ("seed", "mode", "final_success", "sft_success", "sft_per_prompt", "final_per_prompt", "groups", "robot_s",
          "sim_wall_s", "robot_utilisation", "pace", "periodic_eval")
#: Per episode: what the intervention and success curves and the take-over counts need.
EPISODE_FIELDS = ("robot_total_s", "sim_wall_s", "intervened", "autonomous", "takeovers")
#: (column, MLflow key) of the critic's instruments (notebook §6-7), each the mean of the run's last third.
INSTRUMENTS = (("V~MC corr", "critic/v_mc_corr"), ("std A", "critic/adv_std"), ("ESS", "actor/weight_ess"),
               ("clip", "actor/weight_clip_share"), ("w own", "actor/weight_mean_own"),
               ("w operator", "actor/weight_mean_operator"), ("w success", "actor/weight_mean_success"),
               ("w failure", "actor/weight_mean_failure"), ("spread z", "actor/latent_spread"))
#: What a record keeps: the notebook table's instruments, the issue-42 gap of A on chunks that summon the operator
#: within two (logged since session 27) and the same gap of the Monte-Carlo return (since session 29); a run
#: without one records NaN.
RECORDED = INSTRUMENTS + (("A gap summoning", "critic/adv_gap_summoning"),
                          ("G - V gap summoning", "critic/mc_gap_summoning"))


def compact(summary: dict, instruments: dict) -> dict:
    """The record of one run: ``summary``'s fields of FIELDS, its episodes cut to EPISODE_FIELDS."""
    out = {k: summary[k] for k in FIELDS if k in summary}
    out["episodes_history"] = [{k: h[k] for k in EPISODE_FIELDS if k in h} for h in summary["episodes_history"]]
    out["instruments"] = instruments
    return out


def run_instruments(summary: dict, run_dir: Path) -> dict[str, float]:
    """Each instrument's mean over the last third of the run, from its MLflow store (cached beside the run)."""
    cache = Path(run_dir) / "instruments_summary.json"
    cached = json.loads(cache.read_text()) if cache.exists() else {}
    if all(key in cached for _, key in RECORDED):  # a cache from before an instrument was recorded is read again
        return cached
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    client = MlflowClient(summary["mlflow_uri"])
    try:
        client.get_run(summary["mlflow_run_id"])
    except MlflowException:  # the store does not hold the run (copied without it): what the cache has stands
        if cached:
            return {key: cached.get(key, float("nan")) for _, key in RECORDED}
    out = {}
    for _, key in RECORDED:
        values = [m.value for m in sorted(client.get_metric_history(summary["mlflow_run_id"], key),
                                          key=lambda m: m.step)]
        out[key] = float(np.mean(values[-max(1, len(values) // 3):])) if values else float("nan")
    cache.write_text(json.dumps(out))
    return out


def write_record(run_dir: Path, path: Path, instruments=run_instruments) -> tuple[dict, dict]:
    """(summary, record) of the finished run in ``run_dir``, its record written at ``path`` (only when it changed).
    ``instruments(summary, run_dir)``: the instruments of its last third (default: from its MLflow store)."""
    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    got = compact(summary, instruments(summary, run_dir))
    text = json.dumps(got, separators=(",", ":"))
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return summary, got
