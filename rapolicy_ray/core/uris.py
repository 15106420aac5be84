"""Where a run's MLflow store lives, as a URI (no MLflow here: the analysis finds a run's store too)."""

from __future__ import annotations

from pathlib import Path


def sqlite_uri(run_root) -> str:
    """An absolute sqlite URI: relative ones land in Ray's temporary working-dir copy."""
    return f"sqlite:///{Path(run_root).resolve() / 'mlflow.db'}"
