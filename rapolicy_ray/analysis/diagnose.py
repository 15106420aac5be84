"""One PNG of a run's instruments against robot minutes: why its critic's weights help or hurt (issue 11).

Panels: rollout success and intervention rates; the operator (take-over
reasons per episode, its share of the control steps); the critic against
the Monte-Carlo return (correlation, bias); the weights' spread (std of A,
effective sample size, share at the clip); mean weight by the kind of row
(the policy's own, operator, demo buffer, successful and failed episodes);
the actor (spread of F(s, z) over z, chunk error). Learner metrics come per
update group; on the paced clock group g sits at robot time origin + g x
robot_seconds_per_group (summary.json's ``pace``).
``rapolicy diagnose RUN_DIR`` draws it; every online run writes it as ``instruments.png``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..core.metrics import INTERVENTION_RATE, ROBOT_TIME, SUCCESS_RATE
from .plots import pyplot, rolling

WEIGHT_ROWS = ("own", "operator", "demo", "success", "failure")


def _history(client, run_id: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    h = sorted(client.get_metric_history(run_id, key), key=lambda m: m.step)
    return np.array([m.step for m in h], float), np.array([m.value for m in h], float)


def _group_minutes(summary: dict, groups: np.ndarray, robot_steps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Robot minutes of each group: the paced clock's line, else interpolated from the rollout's log."""
    pace = summary.get("pace") or {}
    if pace.get("robot_seconds_per_group") and pace.get("origin_s") is not None:
        return (pace["origin_s"] + groups * pace["robot_seconds_per_group"]) / 60
    g_axis, robot_s = robot_steps
    if len(g_axis) < 2:
        return groups
    return np.interp(groups, g_axis, robot_s) / 60


def instrument_figure(run_dir, out=None, smooth: int = 20) -> Path:
    """``run_dir/instruments.png`` (or ``out``) from the run's MLflow metrics."""
    import mlflow

    run_dir = Path(run_dir)
    path = run_dir / "summary.json"
    if not path.exists():
        raise FileNotFoundError(f"{path} not found: diagnose a finished run's directory (one with summary.json)")
    summary = json.loads(path.read_text())
    client = mlflow.tracking.MlflowClient(tracking_uri=summary["mlflow_uri"])
    rid = summary["mlflow_run_id"]

    def learner(key):
        g, v = _history(client, rid, key)
        return _group_minutes(summary, g, ([], [])), rolling(v, smooth) if len(v) else v

    def rollout(key):
        s, v = _history(client, rid, ROBOT_TIME + key)
        return s / 60, rolling(v, 5) if len(v) else v

    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
    panels = [
        (axes[0, 0], "rollout (rolling 5 log windows)", [(rollout, SUCCESS_RATE, "success, no intervention"),
                                                       (rollout, INTERVENTION_RATE, "intervention rate")]),
        (axes[0, 1], "operator", [(rollout, "operator/step_share", "operator share of steps")]
         + [(rollout, f"operator/takeovers/{k.split('/')[-1]}", k.split("/")[-1].replace("_", " ") + " / episode")
            for k in _reason_keys(client, rid)]),
        (axes[0, 2], "critic against the Monte-Carlo return", [(learner, "critic/v_mc_corr", "corr(V, G)"),
                                                             (learner, "critic/v_mc_bias", "mean V - G")]),
        (axes[1, 0], "advantage weights", [(learner, "critic/adv_std", "std of A"),
                                           (learner, "actor/weight_ess", "effective sample size / batch"),
                                           (learner, "actor/weight_clip_share", "share at the clip")]),
        (axes[1, 1], "mean weight by row", [(learner, f"actor/weight_mean_{r}", r) for r in WEIGHT_ROWS]),
        (axes[1, 2], "actor", [(learner, "actor/latent_spread", "std of F(s, z) over z"),
                               (learner, "actor/chunk_mse", "chunk MSE (recorded vs F(s, z_t))")]),
    ]
    for ax, title, lines in panels:
        for fetch, key, label in lines:
            x, y = fetch(key)
            if len(y):
                ax.plot(x, y, label=label)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("robot minutes")
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=7, loc="best")
    sft, final = summary["sft_success"], summary["final_success"]
    fig.suptitle(f"{summary['task']}: {summary['variant']} seed {summary['seed']}, "
                 f"SFT {sft[0]}/{sft[1]} -> {final[0]}/{final[1]}", fontsize=11)
    fig.tight_layout()
    out = Path(out) if out is not None else run_dir / "instruments.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def _reason_keys(client, run_id: str) -> list[str]:
    run = client.get_run(run_id)
    return sorted(k for k in run.data.metrics if k.startswith(ROBOT_TIME + "operator/takeovers/"))
