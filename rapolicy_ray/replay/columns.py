"""The replay's rows as growable contiguous numpy columns with a FIFO-evictable prefix: a batch is one fancy index
per column (Arrow ``take`` on chunked columns is 1000x slower, RESEARCH.md)."""

from __future__ import annotations

import numpy as np

from .schema import ARRAY_FIELDS, DTYPES, EPISODE_FIELDS, Dims

ALL_FIELDS = ARRAY_FIELDS + EPISODE_FIELDS


class ColumnStore:
    """Growable contiguous numpy columns with a FIFO-evictable prefix."""

    def __init__(self, dims: Dims):
        self.dims = dims
        self.cols = {n: np.empty((1024, *dims.shape(n)), DTYPES[n]) for n in ALL_FIELDS}
        self.base = 0   # global row id of cols[...][0]
        self.n = 0      # rows held

    @property
    def end(self) -> int:
        """Global id one past the last row."""
        return self.base + self.n

    def append(self, new: dict[str, np.ndarray]) -> int:
        k = len(new["chunk_return"])
        if self.n + k > len(self.cols["chunk_return"]):
            size = max(2 * len(self.cols["chunk_return"]), self.n + k)
            for name, a in self.cols.items():
                grown = np.empty((size, *a.shape[1:]), a.dtype)
                grown[: self.n] = a[: self.n]
                self.cols[name] = grown
        for name in ALL_FIELDS:
            self.cols[name][self.n:self.n + k] = new[name]
        start = self.end
        self.n += k
        return start

    def evict_to(self, new_base: int) -> None:
        drop = new_base - self.base
        if drop <= 0:
            return
        for name, a in self.cols.items():
            a[: self.n - drop] = a[drop:self.n]
        self.n -= drop
        self.base = new_base

    def take(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        local = rows - self.base
        return {name: a[local] for name, a in self.cols.items()}
