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

import statistics
import sys
from pathlib import Path

from headline import cell, runs, text, verdict

HERE = Path(__file__).resolve().parent
RESULTS = HERE.parents[1] / "docs" / "RESULTS.md"
P = "state-rel, person-like operator"


def mean_of(pattern: str) -> float:
    return cell(runs(pattern))[0]


def instrument(pattern: str, name: str) -> float:
    """An instrument of the last third of each run (records' ``instruments``), averaged over the seeds."""
    return statistics.mean(r["instruments"][name] for r in runs(pattern) if name in r.get("instruments", {}))


def table(rows: list[tuple[str, str]], extra: list[tuple[str, str]] = ()) -> list[str]:
    """One line per cell: label, SFT start, robot minutes, seeds' successes, mean ± sd; ``extra``: instruments."""
    head = "| cell | SFT start | robot min | successes per seed (of 50) | mean ± sd (seeds) |"
    rule = "| --- | --- | --- | --- | --- |"
    if extra:
        head, rule = head + "".join(f" {n} |" for n, _ in extra), rule + " --- |" * len(extra)
    out = [head, rule]
    for label, pattern in rows:
        got = runs(pattern)
        starts = ", ".join(sorted({f"{r['sft_success'][0]}/{r['sft_success'][1]}" for r in got}))
        minutes = ", ".join(sorted({f"{r['robot_s'] / 60:.0f}" for r in got}))
        seeds = ", ".join(str(r["final_success"][0]) for r in got)
        line = f"| {label} | {starts} | {minutes} | {seeds} | {text(cell(got))} |"
        out.append(line + "".join(f" {instrument(pattern, key):.3f} |" for _, key in extra))
    return out


def compare(pairs: list[tuple[str, str, str, str, str]]) -> list[str]:
    """``- where: A against B: verdict (means, larger sd)`` for each (where, name A, cells A, name B, cells B)."""
    out = []
    for where, na, pa, nb, pb in pairs:
        a, b = cell(runs(pa)), cell(runs(pb))
        out.append(f"- {where}: {na} against {nb}: **{verdict(a, b, f'{na} higher', f'{na} lower')}** (means "
                   f"{a[0]:.1f} and {b[0]:.1f}, the larger seed sd {max(a[1], b[1]):.1f})")
    return out


def prediction(where: str, words: str, held: bool) -> list[str]:
    return [f"Registered before the cells ran ({where}): \"{words}\" **{'Held' if held else 'Failed'}.**"]


T1 = {task: (f"table1/{p}-rapolicy-person-s*", f"table1/{p}-hgdagger-person-s*")
      for task, p in (("plug-charger", "plug"), ("pick-banana", "banana"), ("stack-blocks", "stack"),
                      ("wipe-whiteboard", "wipe"))}
T2 = {"rapolicy": "table2/five-rapolicy-person-s?.json", "hg-dagger": "table2/five-hgdagger-person-s?.json"}
PLUG = {(m, op): f"{folder}/plug-{m}-{op}-s*" for m in ("rapolicy", "w1", "hgdagger")
        for op, folder in (("rel", "rel"), ("person", "operator"), ("poor", "operator"))}


def table_one() -> list[str]:
    rows = [(f"{task}, {m}", pat) for task, pats in T1.items() for m, pat in zip(("rapolicy", "hg-dagger"), pats)]
    held = all(mean_of(T1[t][1]) < mean_of(T1[t][0]) for t in ("pick-banana", "wipe-whiteboard"))
    return table(rows) + [""] + compare([(t, "rapolicy", r, "hg-dagger", h) for t, (r, h) in T1.items()]) + [""] + prediction(
        "table1_jobs.txt, session 16", "Wrong if hg-dagger's mean is at or above rapolicy's on pick-banana or "
        "wipe-whiteboard.", held)


def table_two() -> list[str]:
    rows = [("rapolicy", T2["rapolicy"]), ("hg-dagger", T2["hg-dagger"]),
            ("rapolicy, a chunk at every demo step (stride 1)", "table2/five-rapolicy-person-stride1-s*"),
            ("hg-dagger, a chunk at every demo step (stride 1)", "table2/five-hgdagger-person-stride1-s*"),
            ("rapolicy, perfect operator", "table2/five-rapolicy-perfect-s*"),
            ("hg-dagger, perfect operator", "table2/five-hgdagger-perfect-s*"),
            ("hg-dagger, no operator", "table2/five-hgdagger-nooperator-s*"),
            ("hg-dagger, demos only (no fastest successes)", "table2/five-hgdagger-demosonly-s*")]
    r, h = mean_of(T2["rapolicy"]), mean_of(T2["hg-dagger"])
    return table(rows) + [""] + compare([("five-task", "rapolicy", T2["rapolicy"], "hg-dagger", T2["hg-dagger"])]) + [""] + \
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
    return table(rows, extra) + [""] + compare(pairs)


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


def vision() -> list[str]:
    state = "vision/state-plug-s*|readout/state-plug-s*"
    rows = [("plug-charger, state preset", state),
            ("plug-charger, vision, encoder fine-tuned on its own frames", "ftown/ftown-plug-s*"),
            ("plug-charger, vision, shipped encoder and read-out", "readout600/readout600-plug-s*"),
            ("plug-charger, vision, shipped encoder, no read-out", "vision/vision-plug-s*"),
            ("pick-banana, state preset, catching operator", "vision/state-banana-s*"),
            ("pick-banana, vision, shipped encoder and read-out, catching operator",
             "readout600/readout600-banana-s*")]
    pairs = [("plug-charger", "vision (fine-tuned encoder)", "ftown/ftown-plug-s*", "state", state),
             ("pick-banana", "vision", "readout600/readout600-banana-s*", "state", "vision/state-banana-s*")]
    return table(rows) + [""] + compare(pairs) + [""] + prediction(
        "vision_ftown_jobs.txt, session 25", "Prediction: the vision mean reaches 29.3 of 50 or above (within 5 of "
        "the state preset's 34.3). Wrong if at or below 28.3", mean_of("ftown/ftown-plug-s*") >= 29.3)


BLOCKS = {"table-one": table_one, "table-two": table_two, "weights": weights, "operators": operators,
          "vision": vision}


def markers(name: str) -> tuple[str, str]:
    return (f"<!-- BEGIN {name}, generated by benchmarks/learning/current.py from the records -->",
            f"<!-- END {name} -->")


def render(page: str) -> str:
    """``page`` with every block replaced by what the records give (a block's markers must be in the page)."""
    for name, make in BLOCKS.items():
        begin, end = markers(name)
        if begin not in page or end not in page:
            raise ValueError(f"{RESULTS}: the markers of block {name!r} are missing")
        i, j = page.index(begin), page.index(end) + len(end)
        page = page[:i] + "\n".join([begin, "", *make(), "", end]) + page[j:]
    return page


def main(argv: list[str]) -> int:
    page = RESULTS.read_text()
    fresh = render(page)
    if "--check" in argv:
        if fresh != page:
            print("docs/RESULTS.md is not what the records give: run python benchmarks/learning/current.py")
            return 1
        return 0
    RESULTS.write_text(fresh)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
