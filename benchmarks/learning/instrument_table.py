"""The instruments of notebook §6-7 as one table: per cell, the mean over its seeds of each instrument's
last third of the run (critic against the Monte-Carlo return, spread of A, weights by row kind, the actor's
spread over z). Read from each run's own MLflow store; cached beside it (instruments_summary.json)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rapolicy_ray.experiment.records import INSTRUMENTS as COLUMNS
from rapolicy_ray.experiment.records import run_instruments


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
