"""What an online run writes beside its replay: the summary, and the clocks a resumed run goes on from."""

from __future__ import annotations

import json
import os
from pathlib import Path

#: Where OnlineRun keeps its clocks between jobs: a resumed run's metrics continue on the same axes.
PROGRESS_FILE = "online_progress.json"


def write_json(path, data) -> None:
    Path(path).write_text(json.dumps(data, indent=2, default=str))


def write_progress(run_dir: Path, online_s: float, robot_s: float) -> None:
    """The online and robot clocks so far, replaced atomically: a job killed while writing leaves the previous
    clocks readable."""
    tmp = run_dir / (PROGRESS_FILE + ".tmp")
    tmp.write_text(json.dumps({"online_s": online_s, "robot_s": robot_s}))
    os.replace(tmp, run_dir / PROGRESS_FILE)


def read_progress(run_dir: Path) -> dict:
    """The clocks ``write_progress`` left; empty for a run that never wrote them."""
    path = run_dir / PROGRESS_FILE
    if not path.exists():
        return {}
    data = json.loads(path.read_text())
    return {"online_s": float(data["online_s"]), "robot_s": float(data["robot_s"])}
