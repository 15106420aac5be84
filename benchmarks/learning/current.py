"""docs/RESULTS.md's tables and verdicts, rendered from the committed records: today's answer per claim.

    python benchmarks/learning/current.py           # rewrite the generated blocks of docs/RESULTS.md
    python benchmarks/learning/current.py --check   # exit 1 when a block is not what the records give

Each claim is a table of cells (a cell: the runs of one setting, one record per seed), the statistic of
headline.py (mean over seeds ± their sample standard deviation; a finding when the means differ by more than
the larger standard deviation, else "within the seed spread"), and, where a jobs file registered a prediction
before its cells ran, that prediction in its own words with held or failed computed from the same cells.
tests/test_result_records.py runs the check.
"""

from __future__ import annotations

import sys

from actor_results import (banana_actor, banana_predictions, session_35_predictions, session_36_predictions,
                           sft_ceiling_block, sft_predictions, stack_actor, wide_actor)
from critic_results import critic, critic_banana, critic_predictions, critic_rel, figures
from headline import cell, text, verdict
from result_blocks import INTERVAL, RESULTS, compare, mean_of, notebook_block, prediction, runs, table
import funnels
from stack_wipe_results import session_37_predictions, stack_demos, wipe_recipe

T1 = {task: (f"table1/{p}-rapolicy-person-s*", f"table1/{p}-hgdagger-person-s*")
      for task, p in (("plug-charger", "plug"), ("pick-banana", "banana"), ("stack-blocks", "stack"),
                      ("wipe-whiteboard", "wipe"))}
T2 = {"rapolicy": "table2/five-rapolicy-person-s?.json", "hg-dagger": "table2/five-hgdagger-person-s?.json"}
PLUG = {(m, op): f"{folder}/plug-{m}-{op}-s*" for m in ("rapolicy", "w1", "hgdagger")
        for op, folder in (("rel", "rel"), ("person", "operator"), ("poor", "operator"))}


def table_one() -> list[str]:
    rows = [(f"{task}, {m}", pat) for task, pats in T1.items() for m, pat in zip(("rapolicy", "hg-dagger"), pats)]
    held = all(mean_of(T1[t][1]) < mean_of(T1[t][0]) for t in ("pick-banana", "wipe-whiteboard"))
    return table(rows, [INTERVAL]) + [""] + compare([(t, "rapolicy", r, "hg-dagger", h) for t, (r, h) in T1.items()]) + [
        ""] + prediction(
        "table1_jobs.txt, session 16", "Wrong if hg-dagger's mean is at or above rapolicy's on pick-banana or "
        "wipe-whiteboard.", held) + ["", *funnels.links()]


def table_two() -> list[str]:
    rows = [("rapolicy", T2["rapolicy"]), ("hg-dagger", T2["hg-dagger"]),
            ("rapolicy, a chunk at every demo step (stride 1)", "table2/five-rapolicy-person-stride1-s*"),
            ("hg-dagger, a chunk at every demo step (stride 1)", "table2/five-hgdagger-person-stride1-s*"),
            ("rapolicy, perfect operator", "table2/five-rapolicy-perfect-s*"),
            ("hg-dagger, perfect operator", "table2/five-hgdagger-perfect-s*"),
            ("hg-dagger, no operator", "table2/five-hgdagger-nooperator-s*"),
            ("hg-dagger, demos only (no fastest successes)", "table2/five-hgdagger-demosonly-s*")]
    r, h = mean_of(T2["rapolicy"]), mean_of(T2["hg-dagger"])
    return table(rows, [INTERVAL]) + [""] + compare([("five-task", "rapolicy", T2["rapolicy"], "hg-dagger",
                                                        T2["hg-dagger"])]) + [""] + \
        prediction("table2_jobs.txt, session 16", "Wrong if rapolicy's mean is at or below hg-dagger's, or at or "
                   "below 25.", not (r <= h or r <= 25))


def weights() -> list[str]:
    rows = [(f"plug-charger, {m}, {op} operator".replace("rel operator", "perfect operator"), PLUG[(m, op)])
            for op in ("rel", "person", "poor") for m in ("rapolicy", "w1")]
    rows = [(label.replace(", w1,", ", every weight 1,"), pat) for label, pat in rows]
    extra = [("advantage sd", "critic/adv_std"), ("weight ESS", "actor/weight_ess"),
             ("V against MC return (r)", "critic/v_mc_corr")]
    pairs = [(f"plug-charger, {op} operator".replace("rel", "perfect"), "rapolicy", PLUG[("rapolicy", op)],
              "every weight 1", PLUG[("w1", op)]) for op in ("rel", "person", "poor")]
    state = ("plug-charger, `state` preset", "rapolicy", STATE_PLUG, "every weight 1", "notebook:clip/plug-w1-sigma02")
    rows += [(f"{state[0]}, rapolicy", state[2]), (f"{state[0]}, every weight 1", state[4])]
    return table(rows, extra) + [""] + compare(pairs + [state])


def operators() -> list[str]:
    rows = [(f"plug-charger, {m}, {op}".replace("rel", "perfect").replace("hgdagger", "hg-dagger")
             .replace("w1", "every weight 1"), PLUG[(m, op)]) for op in ("rel", "person", "poor")
            for m in ("rapolicy", "w1", "hgdagger")]
    m = {k: mean_of(v) for k, v in PLUG.items()}
    held = all(m[("rapolicy", op)] <= m[("w1", op)] + 3 and m[("hgdagger", op)] < min(m[("rapolicy", op)],
                                                                                     m[("w1", op)])
               for op in ("person", "poor"))
    return table(rows) + [""] + prediction(
        "operator_jobs.txt, session 15", "Wrong if rapolicy's mean is above every weight 1's by more than 3 with "
        "either operator (the weights earning their place), or if hg-dagger does not fall below the other two.", held)


#: The `state` preset's plug-charger rapolicy cell (11/50 start, perfect operator): six seeds over two jobs files.
STATE_PLUG = "vision/state-plug-s*|readout/state-plug-s*"


def vision() -> list[str]:
    state = STATE_PLUG
    rows = [("plug-charger, state preset", state),
            ("plug-charger, vision, encoder fine-tuned on its own frames", "ftown/ftown-plug-s*"),
            ("plug-charger, vision, shipped encoder and read-out", "readout600/readout600-plug-s*"),
            ("plug-charger, vision, shipped encoder, no read-out", "vision/vision-plug-s*"),
            ("pick-banana, state preset, catching operator", "vision/state-banana-s*"),
            ("pick-banana, vision, shipped encoder and read-out, catching operator",
             "readout600/readout600-banana-s*")]
    shipped = "readout600/readout600-plug-s*"
    pairs = [("plug-charger", "vision (fine-tuned encoder)", "ftown/ftown-plug-s*", "state", state),
             ("plug-charger", "fine-tuned encoder", "ftown/ftown-plug-s*", "shipped encoder", shipped),
             ("plug-charger", "jamming episodes in the read-out", "misaim/misaim-plug-s*", "without", shipped),
             ("plug-charger", "read-out alone", "readonly/readonly-plug-s*", "read-out and features", shipped),
             ("pick-banana", "vision", "readout600/readout600-banana-s*", "state", "vision/state-banana-s*")]
    return table(rows) + [""] + compare(pairs) + [""] + prediction(
        "vision_ftown_jobs.txt, session 25", "Prediction: the vision mean reaches 29.3 of 50 or above (within 5 of "
        "the state preset's 34.3). Wrong if at or below 28.3", mean_of("ftown/ftown-plug-s*") >= 29.3)


def noise() -> list[str]:
    """Exploration noise sigma 0.1 (SPEC §4) against 0.02 (the default since session 27), every learner, from the
    notebook's tables (sections 6.4, 7.3, 9.1, 10)."""
    settings = (("plug-charger, 5/50 start", "paced", "plug"), ("plug-charger, 11/50 start", "clip", "plug"),
                ("pick-banana, catching operator", "clip", "banana"))
    out = ["| setting | learner | sigma 0.1, per seed | mean ± sd | sigma 0.02, per seed | mean ± sd | 0.02 against 0.1 |",
           "| --- | --- | --- | --- | --- | --- | --- |"]
    verdicts = []
    for where, block, task in settings:
        catch = "-catch" if task == "banana" else ""
        for m, name in (("rapolicy", "rapolicy"), ("w1", "every weight 1"), ("hgdagger", "hg-dagger")):
            high, low = (runs(f"notebook:{block}/{task}-{m}{catch}{s}") for s in ("", "-sigma02"))
            verdicts.append(verdict(cell(low), cell(high), "higher", "lower"))
            seeds = [", ".join(str(r["final_success"][0]) for r in got) for got in (high, low)]
            out.append(f"| {where} | {name} | {seeds[0]} | {text(cell(high))} | {seeds[1]} | {text(cell(low))} | "
                       f"**{verdicts[-1]}** |")
    count = ", ".join(f"{verdicts.count(v)} {v}" for v in ("higher", "within the seed spread", "lower"))
    return out + ["", f"sigma 0.02 against 0.1, of {len(verdicts)} comparisons (the notebook's tables; runs not "
                  f"kept): {count}."]


def unrecorded() -> list[str]:
    """Claims measured before runs kept their records: the cells as the notebook's tables last rendered them."""
    c = "notebook:clip/"
    rows = [("plug-charger, rapolicy, sigma 0.02", c + "plug-rapolicy-sigma02"),
            ("plug-charger, aloe, sigma 0.02", c + "plug-aloe-sigma02"), ("plug-charger, expo-ft", c + "plug-expoft"),
            ("plug-charger, hil-serl (from scratch)", c + "plug-hilserl"),
            ("plug-charger, rapolicy, sequential rounds", c + "plug-sequential"),
            ("plug-charger, rapolicy, concurrent", c + "plug-rapolicy"),
            ("pick-banana, rapolicy, catching operator, sigma 0.02", c + "banana-rapolicy-catch-sigma02"),
            ("pick-banana, every weight 1, catching operator, sigma 0.02", c + "banana-w1-catch-sigma02"),
            ("pick-banana, rapolicy, sequential rounds, catching operator, sigma 0.02",
             c + "banana-sequential-catch-sigma02"),
            ("pick-banana, rapolicy, default operator", c + "banana-rapolicy"),
            ("pick-banana, rapolicy, catching operator", c + "banana-rapolicy-catch")]
    pairs = [("plug-charger", "rapolicy", c + "plug-rapolicy-sigma02", "aloe", c + "plug-aloe-sigma02"),
             ("plug-charger", "rapolicy", c + "plug-rapolicy", "sequential rounds", c + "plug-sequential"),
             ("pick-banana, catching operator", "rapolicy", c + "banana-rapolicy-catch-sigma02", "every weight 1",
              c + "banana-w1-catch-sigma02"),
             ("pick-banana", "the catching operator", c + "banana-rapolicy-catch", "the default operator",
              c + "banana-rapolicy")]
    speed = [line for line in notebook_block("async").splitlines() if line.startswith("- ") and "x** in favour" in line]
    return table(rows) + [""] + compare(pairs) + ["", "On the simulated wall clock (notebook §12, the same runs; "
                                                    "the time to the same periodic-evaluation success):", *speed]


BLOCKS = {"table-one": table_one, "table-two": table_two, "weights": weights, "operators": operators,
          "vision": vision, "noise": noise, "unrecorded": unrecorded, "critic": critic, "critic-rel": critic_rel,
          "critic-banana": critic_banana, "sft-ceiling": sft_ceiling_block, "banana-actor": banana_actor}
#: Notebook pages of predictions' verdicts (how §3.1's and §1.1's answers were reached), rendered as RESULTS is.
PREDICTIONS_42 = RESULTS.parent / "notebook" / "issue-42-predictions.md"
#: Every page current.py renders, with its blocks.
PAGES = {RESULTS: BLOCKS, PREDICTIONS_42: {"critic-predictions": critic_predictions},
         RESULTS.parent / "notebook" / "issue-43-session-34.md": {"sft-predictions": sft_predictions,
                                                                 "banana-predictions": banana_predictions,
                                                                 "wide-actor": wide_actor},
         RESULTS.parent / "notebook" / "issue-43-session-35.md": {"session35-predictions": session_35_predictions},
         RESULTS.parent / "notebook" / "issue-43-session-36.md": {"session36-predictions": session_36_predictions,
                                                                 "stack-actor": stack_actor},
         RESULTS.parent / "notebook" / "issue-43-session-37.md": {"session37-predictions": session_37_predictions,
                                                                 "stack-demos": stack_demos, "wipe-recipe": wipe_recipe,
                                                                 "funnel-counts": funnels.block}}


def markers(name: str) -> tuple[str, str]:
    return (f"<!-- BEGIN {name}, generated by benchmarks/learning/current.py from the records -->",
            f"<!-- END {name} -->")


def render(page: str, blocks: dict = BLOCKS, where=RESULTS) -> str:
    """``page`` with every block replaced by what the records give (a block's markers must be in the page)."""
    for name, make in blocks.items():
        begin, end = markers(name)
        if begin not in page or end not in page:
            raise ValueError(f"{where}: the markers of block {name!r} are missing")
        i, j = page.index(begin), page.index(end) + len(end)
        page = page[:i] + "\n".join([begin, "", *make(), "", end]) + page[j:]
    return page


def main(argv: list[str]) -> int:
    stale = []
    for path, blocks in PAGES.items():
        page = path.read_text()
        fresh = render(page, blocks, path)
        if fresh != page:
            stale.append(path.name)
            if "--check" not in argv:
                path.write_text(fresh)
    if "--check" in argv:
        if stale:
            print(f"{', '.join(stale)}: not what the records give: run python benchmarks/learning/current.py")
        return 1 if stale else 0
    figures()
    funnels.draw_all()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
