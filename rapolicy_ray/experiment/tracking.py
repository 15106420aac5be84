"""MLflow from one process (the driver), batched: sqlite dislikes concurrent writers (RESEARCH.md)."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from ..core.uris import sqlite_uri  # noqa: F401 - the store's URI, also read below this layer


#: ``MLFLOW_TRACKING_URI`` as this process started with it. Read once: ``mlflow.set_tracking_uri`` (which
#: every Tracker calls) writes the variable in-process, so a later read would give the last run's URI.
ENV_TRACKING_URI = os.environ.get("MLFLOW_TRACKING_URI", "").strip() or None


def default_uri(run_root, env_uri: str | None = None) -> str:
    """The tracking URI when none is given: ``MLFLOW_TRACKING_URI`` (a cluster's server), else sqlite under the root.

    MLflow itself reads the same variable; honouring it here keeps a cluster job's
    runs on the server rather than in a sqlite file on a network filesystem.
    ``env_uri``: instead of the process's variable.
    """
    return env_uri or ENV_TRACKING_URI or sqlite_uri(run_root)


def artifact_location(uri: str) -> str | None:
    """Where a new experiment keeps its artefacts: beside the sqlite file, or the server's default.

    MLflow's default is ./mlruns of the working directory, which inside a Ray
    job is a temporary copy: figures and summaries would vanish with it.
    """
    if uri.startswith("sqlite:///"):
        return (Path(uri[len("sqlite:///"):]).parent / "artifacts").resolve().as_uri()
    return None


class Tracker:
    """One MLflow run; metrics are buffered and flushed with ``log_batch``."""

    def __init__(self, uri: str, experiment: str, run_name: str, run_id: str | None = None, tags: dict | None = None,
                 artifacts: str | None = None):
        """``artifacts``: where a new experiment keeps its artefacts (a run root's store) instead of the default."""
        import mlflow
        from mlflow.tracking import MlflowClient

        mlflow.set_tracking_uri(uri)
        self.client = MlflowClient(uri)
        exp = self.client.get_experiment_by_name(experiment)
        exp_id = exp.experiment_id if exp else self.client.create_experiment(
            experiment, artifacts or artifact_location(uri))
        if run_id is None:
            run_id = self.client.create_run(exp_id, run_name=run_name, tags=tags or {}).info.run_id
        else:
            self._check_run(run_id, uri)
        self.run_id = run_id
        self.uri = uri
        self._buffer = []

    def _check_run(self, run_id: str, uri: str) -> None:
        from mlflow.exceptions import MlflowException

        try:
            self.client.get_run(run_id)
        except MlflowException as e:
            raise ValueError(f"MLflow run {run_id} is not in the tracking store {uri}: "
                             f"resume with the run's own --mlflow-uri ({e.error_code})") from None

    def reopen(self) -> None:
        """Mark a finished or failed run running again: a resumed job logs into it."""
        self.client.update_run(self.run_id, status="RUNNING")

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
