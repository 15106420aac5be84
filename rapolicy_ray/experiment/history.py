"""A run's histories logged after the fact (the sequential run's, in one process), under the names and on the clocks
that the concurrent run logs live (core/metrics.py): every mode plots on the same axes."""

from __future__ import annotations

from ..core.metrics import eval_values, log_learner_group, log_on_clocks, windows
from .tracking import Tracker


def log_rollout_history(tracker: Tracker, history: list[dict], every_s: float) -> None:
    """The rollout metrics of every mode (``Window.values``: SPEC §6 rates, the operator's, the robot's idle time)
    from an episode history, per ``every_s`` of online time, against every clock.

    The same names and steps as launch.OnlineRun's live logging (``log_on_clocks``), so runs of any mode plot on
    the same axes.
    """
    episodes = 0
    for last, win in windows(history, every_s):
        episodes += win.episodes
        log_on_clocks(tracker, win.values(episodes), last["online_s"], last["robot_total_s"], last.get("sim_wall_s"))
    tracker.flush()


def log_periodic_evals(tracker: Tracker, results: list[dict]) -> None:
    """A sequential run's periodic evaluations, under the names and on the three clocks the concurrent run uses."""
    for r in results:
        log_on_clocks(tracker, eval_values(r), r["online_s"], r["robot_s"], r.get("sim_wall_s"))
    tracker.flush()


def log_learner_history(tracker: Tracker, learner_history: list[dict]) -> None:
    """Per-group learner metrics (step = group), the names launch.OnlineRun uses."""
    for m in learner_history:
        log_learner_group(tracker, m)
    tracker.flush()
