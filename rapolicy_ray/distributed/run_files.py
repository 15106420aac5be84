"""What an online run writes beside its replay: the summary, and the clocks a resumed run goes on from."""

from __future__ import annotations

import json
import os
from pathlib import Path

#: Where OnlineRun keeps its clocks between jobs: a resumed run's metrics continue on the same axes.
PROGRESS_FILE = "online_progress.json"


def write_json(path, data) -> None:
    Path(path).write_text(json.dumps(data, indent=2, default=str))


def write_progress(run_dir: Path, online_s: float, robot_s: float, groups: int = 0, episodes: int = 0) -> None:
    """The online and robot clocks, update groups and recorded episodes so far, replaced atomically: a job killed
    while writing leaves the previous ones readable. A resume reads them to refuse a spent budget and to count the
    episodes a damaged replay file lost."""
    tmp = run_dir / (PROGRESS_FILE + ".tmp")
    tmp.write_text(json.dumps({"online_s": online_s, "robot_s": robot_s, "groups": groups, "episodes": episodes}))
    os.replace(tmp, run_dir / PROGRESS_FILE)


def read_progress(run_dir: Path) -> dict:
    """What ``write_progress`` left; empty for a run that never wrote it (groups and episodes: 0 when a run of an
    earlier release wrote only its clocks)."""
    path = Path(run_dir) / PROGRESS_FILE
    if not path.exists():
        return {}
    try:
        data = json.loads(path.read_text())
        return {"online_s": float(data["online_s"]), "robot_s": float(data["robot_s"]),
                "groups": int(data.get("groups", 0)), "episodes": int(data.get("episodes", 0))}
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(f"{path} is unreadable ({e}); it holds the run's clocks: restore it from a copy of the "
                         "run, or delete it to resume with the clocks at zero") from None


def damage_report(recovery: dict, recorded: int | None) -> tuple[dict, list[str]]:
    """(summary counters, console lines) of a resume's replay recovery (ReplayService.recovery): each damaged
    file named with where it was set aside, and the episodes skipped (recorded before, per the progress file,
    less those read; None when the run predates that count)."""
    damaged = recovery["damaged"]
    lost = max(0, recorded - recovery["episodes_read"]) if recorded else None
    counts = {"replay_damaged_files": len(damaged), "replay_episodes_skipped": lost if damaged else 0}
    lines = [f"replay: {d['file']} is unreadable ({d['error']}); its episodes are skipped and the file is kept as "
             f"{d['set_aside']}" for d in damaged]
    if damaged:
        lines.append(f"replay: {len(damaged)} damaged file(s) set aside; {recovery['episodes_read']} episodes read"
                     + (f" of the {recorded} recorded ({lost} skipped)" if lost is not None else ""))
    return counts, lines
