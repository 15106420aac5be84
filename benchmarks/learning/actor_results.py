"""docs/RESULTS.md §1.1's blocks (issue 43, rendered by current.py): what the expert's demos teach an actor offline
(sft_ceiling.py's records) and pick-banana's online cells with the rescue that completes, the wide actor and the
chunk of 5, each registered prediction judged from the same records."""

from __future__ import annotations

import statistics

import sft_ceiling
from critic_predictions import AUTONOMOUS
from critic_results import _beyond, verdicts
from probe_results import probe_records
from result_blocks import compare, runs, table

#: pick-banana with the catching operator from the `state` 10-demo start (critic_jobs.txt): the rescues' baselines.
BASE = {"hg-dagger": "critic/hgdagger-banana-s*", "rapolicy": "critic/rapolicy-banana-s*",
        AUTONOMOUS: "critic/areset3-banana-s*"}
#: The same setting with a rescue that completes (rescue_jobs.txt), and with the state-rel-wide preset (wide_jobs.txt).
RESCUE = {f"{n}, rescue completes": f"rescue/rc-{p}-banana-s*"
          for n, p in (("hg-dagger", "hgdagger"), ("rapolicy", "rapolicy"), (AUTONOMOUS, "areset3"))}
WIDE = {f"{n}, rescue completes, state-rel-wide": f"wide/wide-rc-{p}-banana-s*"
        for n, p in (("hg-dagger", "hgdagger"), ("rapolicy", "rapolicy"))}
#: ... and with the actor's chunk of 5 steps on the state-rel features (h5_jobs.txt).
H5 = {f"{n}, rescue completes, state-rel, chunk of 5": f"h5/h5-rc-{p}-banana-s*"
      for n, p in (("hg-dagger", "hgdagger"), ("rapolicy", "rapolicy"))}
#: Session 35: h5's cells with a demo row at every step the operator acted (orows_jobs.txt), and the chunk of 5 with
#: the person-like operator, every weight 1 beside (h5_person_jobs.txt); Table I's H = 10 person cells for contrast.
OROWS = {f"{n}, rescue completes, state-rel, chunk of 5, operator rows": f"orows/orows-rc-{p}-banana-s*"
         for n, p in (("hg-dagger", "hgdagger"), ("rapolicy", "rapolicy"))}
PERSON = {f"{n}, person-like, rescue completes, state-rel, chunk of 5": f"h5-person/h5-person-{p}-banana-s*"
          for n, p in (("hg-dagger", "hgdagger"), ("rapolicy", "rapolicy"), ("every weight 1", "w1"))}
TABLE1 = {"rapolicy, person-like (Table I, chunk of 10)": "table1/banana-rapolicy-person-s*"}
#: Session 36: stack-blocks with the same recipe (stack_h5_jobs.txt) beside Table I's stack cells (chunk of 10).
STACK = {"stack-blocks, rapolicy, person-like (Table I, chunk of 10)": "table1/stack-rapolicy-person-s*",
         "stack-blocks, hg-dagger, person-like (Table I, chunk of 10)": "table1/stack-hgdagger-person-s*",
         **{f"stack-blocks, {n}, person-like, rescue completes, state-rel, chunk of 5": f"stack-h5/stack-h5-{p}-s*"
            for n, p in (("rapolicy", "rapolicy"), ("hg-dagger", "hgdagger"))}}
CELLS = {**BASE, **RESCUE, **WIDE, **H5, **OROWS, **PERSON, **TABLE1, **STACK}


def _grasped_not_lifted(h: dict) -> bool | None:
    """Prediction 2 of rescue_jobs.txt: stage_funnel.py's grasped less lifted, mean over the six final policies; None
    until each has its funnel record."""
    got = [g["counts"] for n in (AUTONOMOUS, "hg-dagger")
           for g in probe_records(RESCUE[f"{n}, rescue completes"].replace("-s*", "-s[0-2]"), "funnel")]
    return None if len(got) < 6 else statistics.mean(c["grasped"] - c["lifted (3 cm)"] for c in got) <= 6.2


def _above(a: str, b: str):
    return lambda h: _beyond(h, a, b) > 1


RC, W, C5 = ", rescue completes", ", rescue completes, state-rel-wide", ", rescue completes, state-rel, chunk of 5"
OR, PL = C5 + ", operator rows", ", person-like" + C5


def _reaches_aim(h: dict) -> bool:
    return max(statistics.mean(r["final_success"][0] for r in got) for got in h.values()) >= 43


def _stronger_actor(registered: str, prefix: str, suffix: str, at: str) -> list[tuple]:
    """wide_jobs.txt's and h5_jobs.txt's three predictions, the same words for each change of the actor: the method
    and hg-dagger each above its rescue cell from the `state` start, and one of them at the issue's aim."""
    return [(registered, f"{prefix}-rc-rapolicy's mean (the paper's method{at}) is above rc-rapolicy-banana's by "
             "more than the larger seed sd of the two.", ("rapolicy" + RC, "rapolicy" + suffix), "[0-2]",
             _above("rapolicy" + suffix, "rapolicy" + RC)),
            (registered, f"{prefix}-rc-hgdagger's mean is above rc-hgdagger-banana's by more than the larger seed sd "
             "of the two.", ("hg-dagger" + RC, "hg-dagger" + suffix), "[0-2]",
             _above("hg-dagger" + suffix, "hg-dagger" + RC)),
            (registered, "one of the two means reaches 43 of 50 (85%, the issue's aim).",
             ("rapolicy" + suffix, "hg-dagger" + suffix), "[0-2]", _reaches_aim)]


PREDICTIONS = [
    ("rescue_jobs.txt, session 33, 02:01", "rc-areset3's mean is above areset3-banana's seeds 0-2 by more than the "
     "larger seed sd of the two.", (AUTONOMOUS, AUTONOMOUS + RC), "[0-2]", _above(AUTONOMOUS + RC, AUTONOMOUS)),
    ("rescue_jobs.txt, session 33, 02:01", "on the six final policies of rc-areset3 and rc-hgdagger, stage_funnel.py's "
     "grasped less lifted (3 cm), mean over the policies, is at most 6.2 of 50 (half the 12.4 of the ten "
     "default-operator final policies of areset3-banana and hgdagger-banana, docs/notebook/issue-43-session-31.md).",
     (AUTONOMOUS + RC, "hg-dagger" + RC), "[0-2]", _grasped_not_lifted),
    ("rescue_jobs.txt, session 33, 02:01", "rc-rapolicy's mean (the paper's method) is above rapolicy-banana's seeds "
     "0-2 by more than the larger seed sd.", ("rapolicy", "rapolicy" + RC), "[0-2]", _above("rapolicy" + RC, "rapolicy")),
    ("rescue_jobs.txt, session 33, 02:34", "over seeds 0-4 rc-hgdagger's mean is above hgdagger-banana's (16, 17, 29, "
     "21, 18) by more than the larger seed sd of the two. Wrong if within the spread or below.",
     ("hg-dagger", "hg-dagger" + RC), "[0-4]", _above("hg-dagger" + RC, "hg-dagger")),
    ("rescue_jobs.txt, session 33, 02:34", "over seeds 0-4 rc-areset3's mean is within the seed spread of "
     "areset3-banana's (27, 24, 26, 24, 26). Wrong if above or below it by more than the larger seed sd.",
     (AUTONOMOUS, AUTONOMOUS + RC), "[0-4]", lambda h: abs(_beyond(h, AUTONOMOUS + RC, AUTONOMOUS)) <= 1),
    *_stronger_actor("wide_jobs.txt, session 34, 04:29", "wide", W, ""),
    *_stronger_actor("h5_jobs.txt, session 34, 05:14", "h5", C5, " at H = 5"),
    ("h5_jobs.txt, session 34, 05:44", "over seeds 0-4, h5-rc-rapolicy's mean is within the seed spread of "
     "h5-rc-hgdagger's. Wrong if either is above the other by more than the larger seed sd of the two.",
     ("rapolicy" + C5, "hg-dagger" + C5), "[0-4]", lambda h: abs(_beyond(h, "rapolicy" + C5, "hg-dagger" + C5)) <= 1),
]


SESSION_35 = [
    ("orows_jobs.txt, session 35, 07:21", "orows-rc-rapolicy's mean is above h5-rc-rapolicy's (seeds 0-2) by more "
     "than the larger seed sd of the two.", ("rapolicy" + C5, "rapolicy" + OR), "[0-2]",
     _above("rapolicy" + OR, "rapolicy" + C5)),
    ("orows_jobs.txt, session 35, 07:21", "orows-rc-hgdagger's mean is above h5-rc-hgdagger's (seeds 0-2) by more "
     "than the larger seed sd of the two.", ("hg-dagger" + C5, "hg-dagger" + OR), "[0-2]",
     _above("hg-dagger" + OR, "hg-dagger" + C5)),
    ("orows_jobs.txt, session 35, 07:21", "one of the two means reaches 43 of 50 (85%, the issue's aim).",
     ("rapolicy" + OR, "hg-dagger" + OR), "[0-2]", _reaches_aim),
    ("h5_person_jobs.txt, session 35, 07:15", "h5-person-rapolicy's mean is above table1's banana-rapolicy-person "
     "mean (4.7) by more than the larger seed sd of the two.", ("rapolicy, person-like (Table I, chunk of 10)",
                                                                "rapolicy" + PL), "[0-2]",
     _above("rapolicy" + PL, "rapolicy, person-like (Table I, chunk of 10)")),
    ("h5_person_jobs.txt, session 35, 07:15", "h5-person-rapolicy's mean is at least 20 of 50 (the person-like "
     "operator costs the method less than half of what the perfect one's cells reached). Wrong below 20.",
     ("rapolicy" + PL,), "[0-2]", lambda h: statistics.mean(r["final_success"][0] for r in h["rapolicy" + PL]) >= 20),
    ("h5_person_jobs.txt, session 35, 07:15", "h5-person-w1's mean is within the seed spread of h5-person-rapolicy's "
     "(the critic's weights earn nothing here, as on plug-charger; issue 42). Wrong if they differ by more than the "
     "larger seed sd of the two.", ("every weight 1" + PL, "rapolicy" + PL), "[0-2]",
     lambda h: abs(_beyond(h, "every weight 1" + PL, "rapolicy" + PL)) <= 1),
    ("h5_person_jobs.txt, session 35, 07:15", "h5-person-hgdagger's mean is within the seed spread of "
     "h5-person-rapolicy's. Wrong otherwise.", ("hg-dagger" + PL, "rapolicy" + PL), "[0-2]",
     lambda h: abs(_beyond(h, "hg-dagger" + PL, "rapolicy" + PL)) <= 1),
]


SK, SK5 = "stack-blocks, {}, person-like (Table I, chunk of 10)", "stack-blocks, {}" + PL
SESSION_36 = [
    ("h5_person_jobs.txt, session 36, 10:29", "over seeds 0-4, h5-person-rapolicy's mean is above h5-person-w1's by "
     "more than the larger seed sd of the two (session 35's finding holds at five seeds). Wrong otherwise.",
     ("rapolicy" + PL, "every weight 1" + PL), "[0-4]", _above("rapolicy" + PL, "every weight 1" + PL)),
    ("h5_person_jobs.txt, session 36, 10:29", "over seeds 0-4, h5-person-hgdagger's mean is within the larger seed "
     "sd of h5-person-rapolicy's. Wrong if they differ by more.", ("hg-dagger" + PL, "rapolicy" + PL), "[0-4]",
     lambda h: abs(_beyond(h, "hg-dagger" + PL, "rapolicy" + PL)) <= 1),
    ("stack_h5_jobs.txt, session 36, 10:30", "stack-h5-rapolicy's mean is above table1's stack-rapolicy-person mean "
     "(0.7) by more than the larger seed sd of the two. Wrong otherwise.",
     (SK.format("rapolicy"), SK5.format("rapolicy")), "[0-2]", _above(SK5.format("rapolicy"), SK.format("rapolicy"))),
    ("stack_h5_jobs.txt, session 36, 10:30", "stack-h5-rapolicy's mean is at least 5 of 50. Wrong below 5.",
     (SK5.format("rapolicy"),), "[0-2]",
     lambda h: statistics.mean(r["final_success"][0] for r in h[SK5.format("rapolicy")]) >= 5),
    ("stack_h5_jobs.txt, session 36, 10:30", "stack-h5-hgdagger's mean is within the larger seed sd of "
     "stack-h5-rapolicy's. Wrong otherwise.", (SK5.format("hg-dagger"), SK5.format("rapolicy")), "[0-2]",
     lambda h: abs(_beyond(h, SK5.format("hg-dagger"), SK5.format("rapolicy"))) <= 1),
]


def session_36_predictions() -> list[str]:
    """Session 36's registered predictions (h5_person_jobs.txt's seeds 3-4, stack_h5_jobs.txt), its notebook page."""
    return verdicts(SESSION_36, CELLS)


def stack_actor() -> list[str]:
    """stack-blocks with pick-banana's recipe against Table I's stack cells (the session-36 notebook page)."""
    rows = [(n, p) for n, p in STACK.items() if runs(p)]
    pairs = [("stack-blocks", SK5.format(a), STACK[SK5.format(a)], SK.format(a), STACK[SK.format(a)])
             for a in ("rapolicy", "hg-dagger") if len(runs(STACK[SK5.format(a)])) >= 3]
    return table(rows) + [""] + compare(pairs)


def banana_actor() -> list[str]:
    """pick-banana's rescues, the chunk of 5, its operator rows and its person-like cells, each against its baseline
    (RESULTS; the wide actor's cells: the session-34 notebook page)."""
    rescue = {n: p for n, p in RESCUE.items() if not n.startswith(AUTONOMOUS)}  # its row: the session-34 page
    rows = [(f"pick-banana, catching operator, {n}", p) for n, p in {**rescue, **H5, **OROWS}.items() if runs(p)]
    rows += [(f"pick-banana, {n}", p) for n, p in PERSON.items() if runs(p)]
    pairs = [("pick-banana", a + C5, CELLS[a + C5], a + RC, RESCUE[a + RC]) for a in ("rapolicy", "hg-dagger")]
    pairs += [("pick-banana", "rapolicy" + C5, H5["rapolicy" + C5], "hg-dagger" + C5, H5["hg-dagger" + C5])]
    pairs += [("pick-banana, seeds 0-2", a + OR, CELLS[a + OR], a + C5, CELLS[a + C5].replace("-s*", "-s[0-2].json"))
              for a in ("rapolicy", "hg-dagger") if len(runs(CELLS[a + OR])) >= 3]
    pairs += [("pick-banana, person-like", a + PL, CELLS[a + PL], "rapolicy" + PL, CELLS["rapolicy" + PL])
              for a in ("every weight 1", "hg-dagger") if len(runs(CELLS[a + PL])) >= 3]
    return table(rows) + [""] + compare(pairs)


def wide_actor() -> list[str]:
    """The state-rel-wide actor's cells against the rescue from the `state` start (the session-34 notebook page)."""
    rows = [(f"pick-banana, catching operator, {n}", p) for n, p in {**RESCUE, **WIDE}.items() if runs(p)]
    pairs = [("pick-banana", a + W, CELLS[a + W], a + RC, RESCUE[a + RC]) for a in ("rapolicy", "hg-dagger")]
    return table(rows) + [""] + compare(pairs)


def banana_predictions() -> list[str]:
    """Each registered prediction of those cells, judged on the seeds it names (the issue's notebook page)."""
    return verdicts(PREDICTIONS, CELLS)


def session_35_predictions() -> list[str]:
    """Session 35's registered predictions (orows_jobs.txt, h5_person_jobs.txt), on the session's notebook page."""
    return verdicts(SESSION_35, CELLS)


#: The SFT predictions of the notebook (issue-43-session-34.md): (when registered, the words, the cells, the judge).
SFT_PREDICTIONS = [
    ("03:59", "C1: the same 100 demos with 6,000 steps end at least 10 of 50 above 1,500 steps.",
     ("state-d100-st6000", "state-d100-st1500"), lambda m: m[0] - m[1] >= 10),
    ("03:59", "C2: `state-rel` from the same 100 demos ends at least 10 of 50 above `state` at the same steps.",
     ("state-rel-d100-st1500", "state-d100-st1500", "state-rel-d100-st6000", "state-d100-st6000"),
     lambda m: m[0] - m[1] >= 10 and m[2] - m[3] >= 10),
    ("03:59", "C3: no cell of C1-C2 reaches 43 of 50 (85%).",
     ("state-d100-st1500", "state-d100-st6000", "state-rel-d100-st1500", "state-rel-d100-st6000"),
     lambda m: max(m) < 43),
    *[("04:06", f"{k} ({words}): at least 5 of 50 above `state-rel`, 100 demos, 6,000 steps.",
       (cell, "state-rel-d100-st6000"), lambda m: m[0] - m[1] >= 5)
      for k, words, cell in (("C4", "24,000 steps", "rel-st24000"), ("C5", "the actor's chunk of 5 steps", "rel-h5-st6000"),
                             ("C6", "a 512 x 3 actor", "rel-big-st6000"), ("C7", "300 demos", "rel-d300-st6000"))],
    ("04:06", "C8: no cell of C4-C7 reaches 43 of 50.", ("rel-st24000", "rel-h5-st6000", "rel-big-st6000",
                                                         "rel-d300-st6000"), lambda m: max(m) < 43),
    ("04:31", "S1: on stack-blocks and on wipe-whiteboard, from the expert's 100 demos and 6,000 SFT steps, `state-rel` "
     "with the 512 x 3 actor ends at least 10 of 50 above `state-rel`'s 256 x 2.",
     ("stack-blocks-wide", "stack-blocks-small", "wipe-whiteboard-wide", "wipe-whiteboard-small"),
     lambda m: m[0] - m[1] >= 10 and m[2] - m[3] >= 10),
    ("05:05", "D1: the wide actor's SFT from the same 100 demos with a chunk at every 10th step (the replay's density), "
     "6,000 steps, ends at least 10 of 50 below the same SFT at every step.", ("rel-big-st6000", "wide-stride10"),
     lambda m: m[0] - m[1] >= 10),
    ("05:08", "S2: stack-blocks, the actor's chunk of 5 steps ends at least 10 of 50 above the chunk of 10.",
     ("stack-blocks-h5", "stack-blocks-small"), lambda m: m[0] - m[1] >= 10),
    ("05:08", "S3: stack-blocks, 300 demos end at least 10 above 100 demos.", ("stack-blocks-d300", "stack-blocks-small"),
     lambda m: m[0] - m[1] >= 10),
]


def sft_ceiling_block() -> list[str]:
    """sft_ceiling.py's table (RESULTS §1.1)."""
    return sft_ceiling.table()


def sft_predictions() -> list[str]:
    """Each SFT prediction, judged on the cells' means once every cell has its records (the notebook's page)."""
    got = sft_ceiling.cells()
    rows = []
    for when, words, needs, judge in SFT_PREDICTIONS:
        if all(n in got for n in needs):
            held = judge([statistics.mean(r["successes"] for r in got[n]) for n in needs])
            verdict = "**Held**" if held else "**Failed**"
        else:
            verdict = "not judged yet: its cells lack records"
        rows.append(f"| session 34, {when} | {words} | {verdict} |")
    return ["| registered | prediction | verdict |", "| --- | --- | --- |", *rows]
