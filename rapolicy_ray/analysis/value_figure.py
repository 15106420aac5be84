"""The paper's value figure: V(s_t) per decision, undisturbed and disturbed panels; and its series as JSON/CSV."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .values import ValueRollout

def outcome_text(r: ValueRollout) -> str:
    if r.success:
        return "success"
    return f"failure ({r.failure_reason})" if r.failure_reason else "failure (time limit)"


def plot_values(undisturbed: list[ValueRollout], disturbed: list[ValueRollout], path, title: str) -> Path:
    """Undisturbed rollouts left, disturbed right (one panel when none): V(s_t) per decision, one line each.

    A grey dashed line marks each disturbance; the legend says success or failure.
    """
    from .plots import pyplot

    plt = pyplot()
    from matplotlib.ticker import MaxNLocator

    panels = [("undisturbed", undisturbed)] + ([("disturbed", disturbed)] if disturbed else [])
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.8), sharey=True, squeeze=False)
    for ax, (name, rollouts) in zip(axes[0], panels):
        marked = False
        for i, r in enumerate(rollouts):
            color = f"C{i % 10}"  # the same seed keeps its colour in both panels
            ax.plot(np.arange(r.decisions), r.values, color=color, marker=".", label=f"seed {r.seed}: {outcome_text(r)}")
            for e in r.events:
                # One neutral style: the rollouts' disturbances usually share a decision and would hide each other.
                ax.axvline(e.decision, color="0.3", linestyle="--", linewidth=1.2,
                           label=None if marked else "object knocked away")
                marked = True
        if name == "disturbed":
            d = rollouts[0].disturbance
            name = f"disturbed: {main_object_name(rollouts)} moved {math.hypot(*d.shift):.2f} m at decision {d.at}"
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("decision (action chunk)")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=7)
    axes[0][0].set_ylabel("V(s_t), online critic")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def main_object_name(rollouts: list[ValueRollout]) -> str:
    names = sorted({e.object for r in rollouts for e in r.events})
    return ", ".join(names) or "object (never reached)"


def write_series(rollouts: list[ValueRollout], out: Path, meta: dict) -> tuple[Path, Path]:
    """values.json (meta + one record per rollout) and values.csv (one row per decision)."""
    js = out / "values.json"
    js.write_text(json.dumps({**meta, "rollouts": [r.record() for r in rollouts]}, indent=1))
    cs = out / "values.csv"
    with cs.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["mode", "seed", "decision", "step", "value", "disturbed_here", "success"])
        for r in rollouts:
            mode = r.record()["mode"]
            marks = {e.decision for e in r.events}
            for t in range(r.decisions):
                w.writerow([mode, r.seed, t, int(r.steps[t]), f"{r.values[t]:.6g}", int(t in marks), int(r.success)])
    return js, cs
