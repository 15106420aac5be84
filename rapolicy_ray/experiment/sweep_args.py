"""The ``rapolicy sweep`` / ``jobs/sweep.py`` command line, apart from rapolicy_ray.experiment.sweep so ``--help`` imports no torch."""

from __future__ import annotations

import argparse

DEFAULT_EXPERIMENT = "rapolicy-sweep"


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tasks", required=True, help="comma-separated tasks, e.g. plug-charger,pick-banana")
    p.add_argument("--variants", default="rapolicy", help="comma-separated SPEC §5 variants (rapolicy_ray.config.variants)")
    p.add_argument("--seeds", default="0", help="comma-separated rollout seeds, e.g. 0,1,2")
    p.add_argument("--preset", default="default", help="train preset: debug, state or default")
    p.add_argument("--budget-minutes", type=float, default=None, help="online wall-clock minutes per cell")
    p.add_argument("--robot-minutes", type=float, default=None, help="robot minutes per cell")
    p.add_argument("--groups", type=int, default=None, help="update groups per cell")
    p.add_argument("--learner-workers", type=int, default=None, help="TorchTrainer workers per cell")
    p.add_argument("--rollout-actors", type=int, default=None, help="rollout actors (robots) per cell")
    p.add_argument("--experiment", default=DEFAULT_EXPERIMENT, help="MLflow experiment holding every cell")
    p.add_argument("--sweep-id", default=None, help="tag of this sweep's cells (default: derived from --experiment)")
    p.add_argument("--run-root", default=None, help="cell runs, SFT starts, encoder (default runs/sweep-<experiment>)")
    p.add_argument("--mlflow-uri", default=None, help="tracking URI (default sqlite:///<run root>/mlflow.db)")
    p.add_argument("--sft-checkpoints", default=None, help="task=path,...: SFT starts to use instead of making them")
    p.add_argument("--encoder", default=None, help="pretrained encoder directory (default: the shipped one, docs/ENCODER.md; else <run root>/encoder)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a base-config field for every cell, e.g. --set offline_demos=true (repeatable)")
    p.add_argument("--concurrent", type=int, default=1, help="cells at once as Ray tasks (default 1: in turn)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
