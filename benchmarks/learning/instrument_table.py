"""The instruments of RESULTS §6-7 as one table: per cell, the mean over its seeds of each instrument's
last third of the run (critic against the Monte-Carlo return, spread of A, weights by row kind, the actor's
spread over z). Read from each run's own MLflow store; cached beside it (instruments_summary.json)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: (column, MLflow key) in the table's order.
COLUMNS = (("V~MC corr", "critic/v_mc_corr"), ("std A", "critic/adv_std"), ("ESS", "actor/weight_ess"),
           ("clip", "actor/weight_clip_share"), ("w own", "actor/weight_mean_own"),
           ("w operator", "actor/weight_mean_operator"), ("w success", "actor/weight_mean_success"),
           ("w failure", "actor/weight_mean_failure"), ("spread z", "actor/latent_spread"))


def run_instruments(summary: dict, run_dir: Path) -> dict[str, float]:
    cache = run_dir / "instruments_summary.json"
    if cache.exists():
        return json.loads(cache.read_text())
    from mlflow.tracking import MlflowClient

    client = MlflowClient(summary["mlflow_uri"])
    out = {}
    for _, key in COLUMNS:
        values = [m.value for m in sorted(client.get_metric_history(summary["mlflow_run_id"], key),
                                          key=lambda m: m.step)]
        out[key] = float(np.mean(values[-max(1, len(values) // 3):])) if values else float("nan")
    cache.write_text(json.dumps(out))
    return out


def instrument_table(runs: dict[str, dict], root: Path) -> str:
    rows: dict[str, list[dict]] = {}
    for name, r in runs.items():
        got = r.get("instruments") or run_instruments(r, root / name / "run")  # a record carries its own
        rows.setdefault(r["row"], []).append(got)
    lines = ["| cell | seeds | " + " | ".join(c for c, _ in COLUMNS) + " |", "|" + " --- |" * (len(COLUMNS) + 2)]
    for row, got in rows.items():
        means = [np.mean(v) if (v := [g[k] for g in got if np.isfinite(g[k])]) else None for _, k in COLUMNS]
        cells = ["—" if m is None else f"{m:.2f}" for m in means]
        lines.append(f"| {row} | {len(got)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
