"""A job's stages: each says what it is as it starts and how long it took; the job ends with their table.

A new user's first run spends minutes in render, encoder pretraining, demos and SFT before online learning
starts; a line per stage says which of how many is running, so the wait reads as progress.
"""

from __future__ import annotations

import time
from contextlib import contextmanager


def duration(seconds: float) -> str:
    """``"1 min 23 s"`` / ``"4.2 s"``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"


class Stages:
    """Times the stages of one job. ``total``: how many the job will run (None: not known ahead)."""

    def __init__(self, log=print, total: int | None = None):
        self.log, self.total = log, total
        self.times: list[tuple[str, float]] = []

    @contextmanager
    def stage(self, name: str):
        k = len(self.times) + 1
        of = f"/{self.total}" if self.total else ""
        self.log(f"[stage {k}{of}] {name}")
        t0 = time.perf_counter()
        try:
            yield
        finally:
            seconds = time.perf_counter() - t0
            self.times.append((name, seconds))
            self.log(f"[stage {k}{of}] {name}: {duration(seconds)}")

    def table(self) -> str:
        """Markdown: a row per stage and the total."""
        rows = ["| stage | time |", "| --- | --- |"]
        rows += [f"| {name} | {duration(s)} |" for name, s in self.times]
        rows.append(f"| total | {duration(sum(s for _, s in self.times))} |")
        return "\n".join(rows)
