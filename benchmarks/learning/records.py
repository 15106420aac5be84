"""Committed records of finished learning runs: what the generated blocks of RESULTS.md are rendered from.

A run's directory (runs/, ignored by git) does not outlive the machine it ran on; a fresh checkout had none of
section 8's runs, so its tables could not be re-rendered. Every time a renderer reads a finished run it writes
the run's record here (records/<experiment>/<cell>.json: the summary's fields the tables and figures use, one
compact line per episode, the instruments of its last third), and a cell whose run directory is absent is read
from its record. Records are written by the renderers, never by hand.
"""

from __future__ import annotations

import json
from pathlib import Path

HERE = Path(__file__).resolve().parent
RECORDS = HERE / "records"

# What a record holds is the package's (``rapolicy sweep --jobs`` writes records too): one definition.
from rapolicy_ray.experiment.records import write_record


def path_of(experiment: str, cell: str) -> Path:
    return RECORDS / experiment / f"{cell}.json"


def load_run(experiment: str, cell: str, run_dir: Path, instruments) -> dict | None:
    """The finished run ``cell``: from ``run_dir`` when it is here (its record written or refreshed), else from
    its record, else None. ``instruments(summary, run_dir)`` reads a run's instruments (only when it is here;
    every caller passes it, so no reader rewrites a record without them)."""
    record = path_of(experiment, cell)
    if (run_dir / "summary.json").exists():
        summary, got = write_record(run_dir, record, instruments)
        return {**summary, "instruments": got["instruments"]}
    if record.exists():
        return {**json.loads(record.read_text()), "from_record": True}
    return None


def write_block(path: Path, begin: str, end: str, block: str) -> None:
    """Put ``block`` (which starts with ``begin`` and ends with ``end``) in place of the generated block between those
    markers in the file at ``path``; appended at its end if the file has none yet."""
    text = path.read_text()
    if begin in text:
        text = text[:text.index(begin)] + block + text[text.index(end) + len(end):]
    else:
        text += "\n" + block + "\n"
    path.write_text(text)


def table_rows(block: str) -> list[dict[str, str]]:
    """The data rows of each markdown table in a rendered ``block``, keyed by their first cell, in order."""
    tables: list[dict[str, str]] = []
    in_table = False
    for line in block.splitlines():
        if not line.startswith("|"):
            in_table = False
        elif not in_table:  # a header line opens a table; its separator and data rows follow
            tables.append({})
            in_table = True
        elif not line.startswith("| ---"):
            tables[-1][line.split("|")[1].strip()] = line
    return tables


#: How a row re-rendered from other seeds keeps its earlier line (their runs gone).
EARLIER = "{} (earlier seeds, runs not kept)"


def merge(table: str, old: dict[str, str], order: list[str], earlier: set[str] = frozenset()) -> tuple[str, list[str]]:
    """``table`` (header, separator, rows) with the rows of ``old`` it lacks put back, all in ``order``.

    Returns the table and the names of the rows kept from ``old``: cells whose runs are neither on this
    machine nor recorded keep the figures they were last rendered with rather than vanish. A row named in
    ``earlier`` (re-rendered from other seeds than it was: ``earlier_rows``) keeps its old line too, just below,
    marked as such."""
    lines = table.splitlines()
    new = table_rows(table)[0]
    kept = [name for name in order if name not in new and name in old]
    body = []
    for name in order:
        if name in new:
            body.append(new[name])
            marked = EARLIER.format(name)
            if name in earlier and (marked in old or name in old):
                body.append(old.get(marked) or old[name].replace(f"| {name} |", f"| {marked} |", 1))
        elif name in old:
            body.append(old[name])
    return "\n".join(lines[:2] + body + [line for name, line in new.items() if name not in order]), kept


def seeds_of(line: str, column: int = 3) -> set[str]:
    """The seeds a rendered row names (its ``column``-th cell: "0,1,2")."""
    return set(line.split("|")[column].strip().split(","))


def earlier_rows(fresh: dict[str, str], old: dict[str, str]) -> set[str]:
    """Rows of the ``fresh`` main table (seeds in its third column) whose earlier rendering (marked, or as it
    was) names seeds the fresh one lacks: their earlier line stays until those seeds' runs are here again."""
    out = set()
    for name, line in fresh.items():
        prev = old.get(EARLIER.format(name)) or old.get(name)
        if prev is not None and not seeds_of(prev) <= seeds_of(line):
            out.add(name)
    return out
