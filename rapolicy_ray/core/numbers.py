"""The command line's numbers, checked where each flag is declared (argparse ``type=``), and its one-line errors.

A value outside its range is refused by argparse with the flag's name, before
anything runs: ``rapolicy eval: error: argument --flow-steps: must be an
integer >= 1, got 0``. NaN and infinity are never a number of anything here.
"""

from __future__ import annotations

import argparse
import math


#: The largest run or reset seed: a run's episodes' reset seeds (seed + 1000 r + k) stay 32-bit for a long run of
#: many robots.
MAX_SEED = 2**31 - 1 - 10**8
#: The largest camera image side a flag accepts (px): a frame beyond it is not a camera of these robots.
MAX_IMAGE_SIZE = 2048


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (the usage is in ``--help``), exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def finite(text: str) -> float:
    """Any finite number (a shift in metres, which may be negative)."""
    return _float(text)


def _within(value, ok: bool, what: str):
    """``value`` when ``ok``; else the flag's one-line refusal (argparse adds the flag's name)."""
    if not ok:
        raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
    return value


def count(text: str) -> int:
    """An integer >= 1: episodes, trials, steps, groups, workers."""
    value = _int(text)
    return _within(value, value >= 1, "an integer >= 1")


def index(text: str) -> int:
    """An integer >= 0: a position (the decision a disturbance comes before)."""
    value = _int(text)
    return _within(value, value >= 0, "an integer >= 0")


def seed(text: str) -> int:
    """A reset or run seed: an integer in [0, MAX_SEED] (the episodes' own seeds stay 32-bit)."""
    value = _int(text)
    return _within(value, 0 <= value <= MAX_SEED, f"an integer in [0, {MAX_SEED}]")


def positive(text: str) -> float:
    """A finite number > 0: minutes of a budget."""
    value = _float(text)
    return _within(value, value > 0, "a finite number > 0")


def non_negative(text: str) -> float:
    """A finite number >= 0: a noise scale."""
    value = _float(text)
    return _within(value, value >= 0, "a finite number >= 0")


def image_size(text: str) -> int:
    """A camera image side in pixels, 16 to MAX_IMAGE_SIZE."""
    value = _int(text)
    return _within(value, 16 <= value <= MAX_IMAGE_SIZE, f"an image side of 16 to {MAX_IMAGE_SIZE} px")
