"""Progress that reads on a terminal and in a file.

On a terminal, a tqdm bar. Written to a file (``ray job submit``'s logs,
``make run > log``) a bar's carriage-return updates pile up into thousands of
lines' worth of one line; there the same bar prints one plain line every
``FILE_PERIOD_S`` seconds and one at the end instead.
"""

from __future__ import annotations

import sys

from tqdm import tqdm

#: Seconds between progress lines when the output is not a terminal.
FILE_PERIOD_S = 30.0


class _Lines:
    """A file-like that turns a bar's carriage-return refreshes into whole lines."""

    def __init__(self, stream):
        self.stream = stream

    def write(self, text: str) -> None:
        for part in text.replace("\r", "\n").split("\n"):
            if part.strip():
                self.stream.write(part.rstrip() + "\n")

    def flush(self) -> None:
        self.stream.flush()


def bar(iterable=None, *, total: int | None = None, desc: str, unit: str, enabled: bool = True, stream=None):
    """A progress bar over ``iterable`` (or ``total`` updates); off when not ``enabled``."""
    stream = stream if stream is not None else sys.stderr
    if not enabled:
        return tqdm(iterable, total=total, disable=True)
    if getattr(stream, "isatty", lambda: False)():
        return tqdm(iterable, total=total, desc=desc, unit=unit, file=stream)
    return tqdm(iterable, total=total, desc=desc, unit=unit, file=_Lines(stream), ascii=True,
                mininterval=FILE_PERIOD_S, maxinterval=FILE_PERIOD_S, dynamic_ncols=False, ncols=100)
