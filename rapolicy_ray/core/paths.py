"""A directory the user names (``--run-dir``, ``--out``): checked before any work, made with a clear error."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path


def check_directory(path, what: str) -> Path:
    """``path`` when it is a directory or can be made one; a one-line error naming ``what`` and the fix otherwise.
    Nothing is created: a command refused later leaves no empty directory behind."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ValueError(f"{what} {p} is a file, not a directory; pick a directory (it is made if absent)")
    parent = next(a for a in (p, *p.parents) if a.exists())
    if not parent.is_dir():
        raise ValueError(f"{what} {p} cannot be made: {parent} is a file, not a directory; pick another path")
    try:  # made and removed at once: the one test that holds for every user and file system (root included)
        os.rmdir(tempfile.mkdtemp(prefix=".rapolicy-probe-", dir=parent))
    except OSError as e:
        raise ValueError(f"{what} {p} cannot be made: {parent} refuses new directories ({e.strerror}); pick a "
                         "directory you can write") from None
    return p


def make_directory(path, what: str) -> Path:
    """``path`` made (with its parents); an OS refusal (a read-only or virtual file system) in one line."""
    p = check_directory(path, what)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{what} {p} cannot be made ({e.strerror}); pick a directory you can write") from None
    return p


def read_json_file(path, fix: str = ""):
    """The JSON in ``path``; a file that is not JSON is named, with where it breaks and ``fix``."""
    p = Path(path)
    try:
        return json.loads(p.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        where = f"{e.msg} at line {e.lineno}, column {e.colno}" if isinstance(e, json.JSONDecodeError) else str(e)
        raise ValueError(f"{p} is not valid JSON ({where}){'; ' + fix if fix else ''}") from None
