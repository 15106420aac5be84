"""Issue 43's stage funnels, one PNG per task: the SFT start beside the final policies of the cells named here, each
cell's stage counts averaged over its seeds (stage_funnel.py's records: `--record`, one JSON line per policy).
Rendered by current.py: the PNGs linked from Table I's block in RESULTS §1, the counts on the issue-43 notebook page of
session 37 (block `funnel-counts`); a task whose start or finals have no record says so.

The cells are fixed here, not picked by their results: per task the paper's method and hg-dagger (or, on
plug-charger, the critic issue's variant that met its aim) in the latest setting that has funnel records.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

import stage_funnel
from headline import RECORDS

IMAGES = Path(__file__).resolve().parents[2] / "docs" / "images" / "results" / "funnel"

#: task -> (the start's record: a file and its policy's line, [(cell label, its seeds' records by glob)]).
FUNNELS = {
    "plug-charger": (("critic/funnel/sft-start.json", None),
                     [("rapolicy, perfect operator", "critic/funnel/rapolicy-plug-s[0-4].json"),
                      ("actor-reset + fastest-autonomous + offline demos", "critic/funnel/areset3-plug-s[0-4].json")]),
    "pick-banana": (("h5/funnel/start-and-finals-s0-2.json", "runs/results/starts/state-rel-h5/pick-banana/policy"),
                    [("rapolicy, catching operator, chunk of 5",
                      "h5/funnel/start-and-finals-s0-2.json#h5-rc-rapolicy-banana"),
                     ("hg-dagger, catching operator, chunk of 5",
                      "h5/funnel/start-and-finals-s0-2.json#h5-rc-hgdagger-banana")]),
    "stack-blocks": (("funnel/stack-h5.jsonl", "runs/results/starts/state-rel-h5/stack-blocks/policy"),
                     [("hg-dagger, person-like, chunk of 5", "funnel/stack-h5.jsonl#stack-h5-hgdagger"),
                      ("rapolicy, person-like, chunk of 5, demos in the demo buffer",
                       "stack-od/funnel/stack-od-rapolicy-s[0-2].json"),
                      ("hg-dagger, person-like, chunk of 5, demos in the demo buffer",
                       "stack-od/funnel/stack-od-hgdagger-s[0-2].json")]),
    "wipe-whiteboard": (("wipe-h5/funnel/start.json", None),
                        [("rapolicy, person-like, chunk of 5, demos in the demo buffer",
                          "wipe-h5/funnel/wipe-od-rapolicy-s[0-2].json")]),
}


def _lines(pattern: str) -> list[dict]:
    """The records a pattern names: ``GLOB`` (every line of each file), or ``FILE#NAME`` (the lines of FILE whose
    policy lies under a run named NAME-s<seed>)."""
    glob, _, name = pattern.partition("#")
    got = [json.loads(line) for f in sorted(RECORDS.glob(glob)) for line in f.read_text().splitlines() if line]
    return [r for r in got if not name or Path(r["policy"]).parts[-3].rsplit("-s", 1)[0] == name]


def _mean_row(label: str, got: list[dict]) -> dict:
    """One bar group: ``got``'s stage counts and successes averaged over its policies."""
    counts = {k: statistics.mean(r["counts"][k] for r in got) for k in got[0]["counts"]}
    n = len(got)
    return {"policy": f"{label} ({n} polic{'y' if n == 1 else 'ies'})", "counts": counts,
            "success": statistics.mean(r["success"] for r in got), "trials": got[0]["trials"]}


def rows_of(task: str) -> list[dict] | None:
    """The start's row and each cell's mean row, None until the start and one cell have records."""
    (start_file, start_policy), cells = FUNNELS[task]
    start = [r for r in _lines(start_file) if start_policy is None or r["policy"] == start_policy][:1]
    rows = [_mean_row(label, got) for label, pattern in cells if (got := _lines(pattern))]
    return [_mean_row("SFT start", start), *rows] if start and rows else None


def block() -> list[str]:
    """The funnel counts, a line per task: its PNG, its stages, each row's counts; or what is missing (for a page
    under docs/notebook/: its links go up one folder)."""
    out = []
    for task in FUNNELS:
        rows = rows_of(task)
        if rows is None:
            out.append(f"- {task}: no funnel yet (the start's or the final policies' stage_funnel.py records are "
                       "missing)")
            continue
        stages = list(rows[0]["counts"])
        counts = "; ".join(f"{r['policy']}: " + ", ".join(f"{r['counts'][s]:.0f}" for s in stages)
                           + f", {r['success']:.0f}" for r in rows)
        out.append(f"- {task} ([PNG](../images/results/funnel/{task}-start-and-finals.png)), {', '.join(stages)}, "
                   f"success, of {rows[0]['trials']} (mean over each cell's final policies): {counts}")
    out.append("- five-task: no funnel (stage_funnel.py has a probe per single task, none for the five prompts)")
    return out


def links() -> list[str]:
    """Table I's line: each task's PNG, or that it has none (the counts: the issue-43 notebook page's block)."""
    have = [t for t in FUNNELS if rows_of(t) is not None]
    pngs = ", ".join(f"[{t}](images/results/funnel/{t}-start-and-finals.png)" for t in have)
    missing = ", ".join([t for t in FUNNELS if t not in have] + ["five-task"])
    return ["Where episodes stop (`stage_funnel.py`, no operator or noise; each start beside the finals `funnels.py` "
            f"names; counts: [notebook](notebook/issue-43-session-37.md)): {pngs}; none yet: {missing}."]


def draw_all() -> None:
    """Each task's PNG that has rows (current.py's figures)."""
    IMAGES.mkdir(parents=True, exist_ok=True)
    for task in FUNNELS:
        rows = rows_of(task)
        if rows is not None:
            stage_funnel.draw(task, rows, str(IMAGES / f"{task}-start-and-finals.png"))
