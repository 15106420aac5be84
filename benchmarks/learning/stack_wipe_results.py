"""Issue 43's cells on stack-blocks and wipe-whiteboard from session 37 on (rendered by current.py into the session's
notebook page): the start's demonstrations in the demo buffer (stack_od_jobs.txt), the recipe of pick-banana on
wipe-whiteboard with and without them (wipe_h5_jobs.txt), and each registered prediction judged from the records
(the funnels' PNGs and counts: funnels.py)."""

from __future__ import annotations

import statistics

from actor_results import PL, STACK
from critic_results import _beyond, verdicts
from probe_results import probe_records
from result_blocks import compare, runs, table

SK5, OD = "stack-blocks, {}" + PL, ", demos in the demo buffer"
#: stack_h5's cells, and the same with the start's 30 demos in the demo buffer at every step (stack_od_jobs.txt).
STACK_OD = {SK5.format(n) + OD: f"stack-od/stack-od-{p}-s*" for n, p in (("rapolicy", "rapolicy"),
                                                                      ("hg-dagger", "hgdagger"))}
WP, WT1 = "wipe-whiteboard, rapolicy" + PL, "wipe-whiteboard, rapolicy, person-like (Table I, chunk of 10)"
#: wipe-whiteboard with the same recipe from a 20-demo start, with and without the demos (wipe_h5_jobs.txt).
WIPE = {WT1: "table1/wipe-rapolicy-person-s*", WP: "wipe-h5/wipe-h5-rapolicy-s*",
        WP + OD: "wipe-h5/wipe-od-rapolicy-s*"}
CELLS = {**STACK, **STACK_OD, **WIPE}


def _mean(h: dict, name: str) -> float:
    return statistics.mean(r["final_success"][0] for r in h[name])


def _grasps_kept(h: dict) -> bool | None:
    """Prediction 1 of stack_od_jobs.txt: stage_funnel.py's grasped, mean over the six final policies (their funnel
    records beside the runs' records); None until each has one."""
    got = [g["counts"]["grasped"] for p in STACK_OD.values() for g in probe_records(p.replace("-s*", "-s[0-2]"),
                                                                                      "funnel")]
    return None if len(got) < 6 else statistics.mean(got) >= 45


SESSION_37 = [
    ("stack_od_jobs.txt, session 37, 14:37", "on the six final policies, stage_funnel.py's grasped, mean over the "
     "policies, is at least 45 of 50. Wrong below 45.", tuple(STACK_OD), "[0-2]", _grasps_kept),
    ("stack_od_jobs.txt, session 37, 14:37", "stack-od-rapolicy's mean is at least the start's 3 of 50. Wrong below 3.",
     (SK5.format("rapolicy") + OD,), "[0-2]", lambda h: _mean(h, SK5.format("rapolicy") + OD) >= 3),
    ("stack_od_jobs.txt, session 37, 14:37", "stack-od-hgdagger's mean is at least the start's 3 of 50. Wrong below "
     "3.", (SK5.format("hg-dagger") + OD,), "[0-2]", lambda h: _mean(h, SK5.format("hg-dagger") + OD) >= 3),
    ("stack_od_jobs.txt, session 37, 14:37", "stack-od-rapolicy's mean is above stack-h5-rapolicy's (1.0) by more "
     "than the larger seed sd of the two. Wrong otherwise.", (SK5.format("rapolicy"), SK5.format("rapolicy") + OD),
     "[0-2]", lambda h: _beyond(h, SK5.format("rapolicy") + OD, SK5.format("rapolicy")) > 1),
    ("wipe_h5_jobs.txt, session 37, 14:51", "wipe-h5-rapolicy's mean is below the start's 8 of 50 (the online replay "
     "alone does not hold the start, as on stack-blocks and in Table I). Wrong at 8 or above.", (WP,), "[0-2]",
     lambda h: _mean(h, WP) < 8),
    ("wipe_h5_jobs.txt, session 37, 14:51", "wipe-od-rapolicy's mean is at least the start's 8 of 50. Wrong below 8.",
     (WP + OD,), "[0-2]", lambda h: _mean(h, WP + OD) >= 8),
    ("wipe_h5_jobs.txt, session 37, 14:51", "wipe-od-rapolicy's mean is above wipe-h5-rapolicy's by more than the "
     "larger seed sd of the two. Wrong otherwise.", (WP, WP + OD), "[0-2]", lambda h: _beyond(h, WP + OD, WP) > 1),
]


def session_37_predictions() -> list[str]:
    """Session 37's registered predictions, judged on the seeds each names."""
    return verdicts(SESSION_37, CELLS)


def stack_demos() -> list[str]:
    """stack-blocks with the demos in the demo buffer, against the same cells without them (stack_h5_jobs.txt)."""
    rows = [(n, p) for n, p in CELLS.items() if "chunk of 5" in n and runs(p)]
    pairs = [("stack-blocks", SK5.format(a) + OD, STACK_OD[SK5.format(a) + OD], SK5.format(a), STACK[SK5.format(a)])
             for a in ("rapolicy", "hg-dagger") if len(runs(STACK_OD[SK5.format(a) + OD])) >= 3]
    return table(rows) + [""] + compare(pairs)


def wipe_recipe() -> list[str]:
    """wipe-whiteboard with the recipe, with and without the demos, beside Table I's wipe cell."""
    rows = [(n, p) for n, p in WIPE.items() if runs(p)]
    pairs = [("wipe-whiteboard", WP + OD, WIPE[WP + OD], WP, WIPE[WP])] if all(
        len(runs(WIPE[n])) >= 3 for n in (WP, WP + OD)) else []
    return table(rows) + [""] + compare(pairs)
