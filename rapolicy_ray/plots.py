"""PNG figures of a run: rollout success and intervention rates against online and robot minutes."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def rolling(x: np.ndarray, k: int) -> np.ndarray:
    if len(x) == 0:
        return x
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0))
    n = np.minimum(np.arange(1, len(x) + 1), k)
    return (c[1:] - c[np.maximum(0, np.arange(1, len(x) + 1) - k)]) / n


def rollout_curves(history: list[dict], path, title: str, window: int = 10) -> Path:
    """Two panels (online minutes, robot minutes), each with SR and IR over a rolling window."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), sharey=True)
    h = sorted(history, key=lambda s: s["online_s"])
    sr = rolling(np.array([s["autonomous"] for s in h]), window)
    ir = rolling(np.array([s["intervened"] for s in h]), window)
    for ax, xs, label in ((axes[0], [s["online_s"] / 60 for s in h], "online minutes"),
                          (axes[1], [s["robot_total_s"] / 60 for s in h], "robot minutes")):
        ax.plot(xs, sr, label="success rate (no intervention)", color="tab:green")
        ax.plot(xs, ir, label="intervention rate", color="tab:red")
        ax.set_xlabel(label)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"rolling mean over {window} episodes")
    axes[0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
