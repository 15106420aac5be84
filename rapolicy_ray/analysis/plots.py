"""PNG figures: a run's rollout success and intervention rates against online and robot minutes, and comparisons."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def rolling(x: np.ndarray, k: int) -> np.ndarray:
    if len(x) == 0:
        return x
    c = np.cumsum(np.insert(x.astype(float), 0, 0.0))
    n = np.minimum(np.arange(1, len(x) + 1), k)
    return (c[1:] - c[np.maximum(0, np.arange(1, len(x) + 1) - k)]) / n


def pyplot():
    """matplotlib.pyplot on the Agg backend: PNGs without a display (clusters, CI)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def rollout_curves(history: list[dict], path, title: str, window: int = 10) -> Path:
    """Two panels (online minutes, robot minutes), each with SR and IR over a rolling window."""
    plt = pyplot()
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


def task_panels(curves: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]], path, xlabel: str, ylabel: str,
                title: str) -> Path:
    """One panel per task, one line per variant: ``curves[task][variant] = (x, y)``."""
    plt = pyplot()
    tasks = list(curves)
    fig, axes = plt.subplots(1, len(tasks), figsize=(max(6.5, 4.2 * len(tasks)), 3.6), sharey=True, squeeze=False)
    for ax, task in zip(axes[0], tasks):
        for variant, (x, y) in curves[task].items():
            keep = np.isfinite(y)
            # A run with one or two log intervals (a short sequential round) is a point, not an invisible line.
            ax.plot(x[keep], y[keep], label=variant, marker="o" if len(np.unique(x[keep])) < 3 else None)
        ax.set_title(task)
        ax.set_xlabel(xlabel)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(ylabel)
    axes[0][-1].legend(loc="best", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)


def bars(values: dict[str, tuple[float, float]], path, ylabel: str, title: str) -> Path:
    """One bar per name, ``values[name] = (mean, std)``, the std as an error bar."""
    plt = pyplot()
    names = list(values)
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(names)), 3.6))
    ax.bar(names, [values[n][0] for n in names], yerr=[values[n][1] for n in names], capsize=4, color="tab:blue")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    ax.tick_params(axis="x", rotation=30)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return Path(path)
