"""One way to reject a name that is not among the valid ones: with the closest valid name."""

from __future__ import annotations

import difflib
from typing import Iterable


def unknown(what: str, name: str, valid: Iterable[str]) -> ValueError:
    """``ValueError("unknown <what> 'x'. Did you mean 'y'? Valid <what>s: ...")``."""
    valid = list(valid)
    close = difflib.get_close_matches(name, valid, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    return ValueError(f"unknown {what} {name!r}.{hint} Valid: {', '.join(valid)}")


def pick(table: dict, name: str, what: str):
    """``table[name]``, or the ValueError of ``unknown``."""
    if name not in table:
        raise unknown(what, name, table)
    return table[name]
