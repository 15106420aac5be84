"""MLflow from one process (the driver), batched: sqlite dislikes concurrent writers (RESEARCH.md)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def sqlite_uri(run_root) -> str:
    """An absolute sqlite URI: relative ones land in Ray's temporary working-dir copy."""
    return f"sqlite:///{Path(run_root).resolve() / 'mlflow.db'}"


class Tracker:
    """One MLflow run; metrics are buffered and flushed with ``log_batch``."""

    def __init__(self, uri: str, experiment: str, run_name: str, run_id: str | None = None, tags: dict | None = None):
        import mlflow
        from mlflow.tracking import MlflowClient

        mlflow.set_tracking_uri(uri)
        self.client = MlflowClient(uri)
        exp = self.client.get_experiment_by_name(experiment)
        exp_id = exp.experiment_id if exp else self.client.create_experiment(experiment)
        if run_id is None:
            run_id = self.client.create_run(exp_id, run_name=run_name, tags=tags or {}).info.run_id
        self.run_id = run_id
        self.uri = uri
        self._buffer = []

    def params(self, params: dict[str, str]) -> None:
        from mlflow.entities import Param

        items = [Param(k, str(v)[:6000]) for k, v in params.items()]
        for i in range(0, len(items), 100):
            self.client.log_batch(self.run_id, params=items[i:i + 100])

    def metric(self, key: str, value: float, step: int) -> None:
        from mlflow.entities import Metric

        if value is None or not np.isfinite(value):
            return
        self._buffer.append(Metric(key, float(value), int(time.time() * 1000), int(step)))

    def flush(self) -> None:
        for i in range(0, len(self._buffer), 900):
            self.client.log_batch(self.run_id, metrics=self._buffer[i:i + 900])
        self._buffer = []

    def artifact(self, path) -> None:
        self.client.log_artifact(self.run_id, str(path))

    def tag(self, key: str, value) -> None:
        self.client.set_tag(self.run_id, key, str(value))

    def finish(self, status: str = "FINISHED") -> None:
        self.flush()
        self.client.set_terminated(self.run_id, status)
