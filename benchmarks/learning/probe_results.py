"""The probes' records under RESULTS §3.1's critic blocks (issue 42): a fresh actor retrained offline on each run's
demo rows (retrain_probe.py), what a take-over costs each run's return (takeover_probe.py) and whether each final
policy, alone, would summon the operator (stage_funnel.py). Each probe's record of a run lies beside the run's
record, under the probe's folder."""

from __future__ import annotations

import json
import statistics

import headline

def probe_record(record, kind: str = "takeover"):
    """Where a probe's record of a run is kept: beside the run's record, under ``retrain/`` (retrain_probe.py),
    ``takeover/`` (takeover_probe.py) or ``funnel/`` (stage_funnel.py on its final policy)."""
    return record.parent / kind / record.name


def probe_records(pattern: str, kind: str) -> list[dict]:
    """The probe records of a cell's runs that have one."""
    return [json.loads(f.read_text()) for f in (probe_record(r, kind) for r in
            sorted(headline.RECORDS.glob(pattern + ".json"))) if f.exists()]


def retrained(pattern: str) -> list[tuple[str, int, int, int | None]]:
    """(run, online final, retrained offline, the SFT start fine-tuned on the same rows or None) of each run of a cell
    that has a retrain_probe record."""
    out = []
    for f in sorted(headline.RECORDS.glob(pattern if pattern.endswith(".json") else pattern + ".json")):
        fresh, tuned = probe_record(f, "retrain"), probe_record(f, "retrain-from-sft")
        if fresh.exists():
            online = json.loads(f.read_text())["final_success"][0]
            out.append((f.stem, online, json.loads(fresh.read_text())["success"][0],
                        json.loads(tuned.read_text())["success"][0] if tuned.exists() else None))
    return out


def retrain_table(cells: dict[str, str]) -> list[str]:
    """Each run's online final beside the fresh actor retrained offline on its demo rows (the extraction gap)."""
    rows = [(n, retrained(pattern)) for n, pattern in cells.items()]
    rows = [(n, got) for n, got in rows if got]
    if not rows:
        return []
    out = ["", "The extraction gap: each run's online final against a fresh actor trained offline on that run's demo "
           "rows (`retrain_probe.py RUN SFT --rows demo --record ...`, 50 trials each), and where probed, the SFT start "
           "fine-tuned on the same rows with its input statistics refit (`... --from-sft --restandardise`):", "",
           "| cell | online, per seed | retrained offline, per seed | mean gap | the SFT start fine-tuned, per seed |",
           "| --- | --- | --- | --- | --- |"]
    for n, got in rows:
        gap = statistics.mean(r - o for _, o, r, _ in got)
        tuned = ", ".join(str(t) for *_, t in got if t is not None) or "—"
        out.append(f"| {n} | {', '.join(str(o) for _, o, _, _ in got)} | {', '.join(str(r) for _, _, r, _ in got)} | "
                   f"{gap:+.1f} | {tuned} |")
    return out


def takeover_table(cells: dict[str, str]) -> list[str]:
    """Per cell (name: its records' glob), the means over its runs of takeover_probe.py's records: does a take-over
    cost the return anything?"""
    rows = []
    for n, pattern in cells.items():
        got = probe_records(pattern, "takeover")
        if got:
            e = lambda kind, key: statistics.mean(g["episodes"][kind][key] for g in got)  # noqa: E731
            gaps = [f"{statistics.mean(g[k] for g in got):+.2f}" for k in ("mc_gap", "adv_gap")]
            rows.append(f"| {n} | {len(got)} | {e('with_takeover', 'success'):.0%}, {e('without', 'success'):.0%} | "
                        f"{e('with_takeover', 'length_of_successes'):.1f}, {e('without', 'length_of_successes'):.1f} | "
                        f"{' | '.join(gaps)} |")
    if not rows:
        return []
    return ["", "What a take-over costs the return (`takeover_probe.py RUN --record ...`, each run's final replay and "
            "critic, means over its runs): the success share and the steps of a successful episode, with a take-over "
            "and without; on the policy's own chunks, the gap of those after which the operator takes over against "
            "the rest, of G - V(s) (the sparse return's truth) and of the critic's A, in sds of each:", "",
            "| cell | runs | success, with and without | steps of a success, with and without | G - V gap | A gap |",
            "| --- | --- | --- | --- | --- | --- |"] + rows


def funnel_line(cells: dict[str, str]) -> list[str]:
    """The final policies evaluated alone (stage_funnel.py --record): in how many episodes the operator's rule
    would have taken over, and how many of those the policy finished on its own."""
    parts = []
    for n, pattern in cells.items():
        got = probe_records(pattern, "funnel")
        if got:
            trips = statistics.mean(g["would_summon"].get("any", 0) for g in got)
            won = statistics.mean(g["would_summon"].get("any, in a success", 0) for g in got)
            parts.append(f"{n} {trips:.1f} (of them {won:.1f} succeeded alone; {len(got)} runs)")
    start = headline.RECORDS / "critic/funnel/sft-start.json"
    if not parts or not start.exists():
        return []
    s0 = json.loads(start.read_text())["would_summon"]
    return ["", "The final policies on the 50 evaluation seeds with no operator (`stage_funnel.py --record`): the "
            "episodes in which the perfect operator's rule would have taken over, mean over runs: the SFT start "
            f"{s0.get('any', 0)} (of them {s0.get('any, in a success', 0)} succeeded alone), " + ", ".join(parts)]


def takeover_figure(cells: dict[str, str], path) -> None:
    """A PNG of takeover_table's gaps, one line per cell, each run a dot: the sparse return's G - V gap of the
    policy's chunks before a take-over beside the critic's A gap, with 0 and the must-show's -0.5 marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    got = {n: probe_records(p, "takeover") for n, p in cells.items()}
    got = {n: g for n, g in got.items() if g}
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(got) + 1.4))
    for y, (n, g) in enumerate(got.items()):
        for k, (key, colour, label) in enumerate((("mc_gap", "tab:blue", "G - V (the sparse return)"),
                                                  ("adv_gap", "tab:red", "the critic's A"))):
            xs = [r[key] for r in g]
            ax.scatter(xs, [y + 0.15 * (k - 0.5)] * len(xs), s=14, color=colour, label=label if y == 0 else None)
            ax.plot([statistics.mean(xs)] * 2, [y + 0.15 * (k - 0.5) - 0.12, y + 0.15 * (k - 0.5) + 0.12], color=colour)
    ax.axvline(0.0, color="grey", lw=0.8)
    ax.axvline(-0.5, color="grey", lw=0.8, ls="--")
    ax.set_yticks(range(len(got)), list(got), fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("chunks before a take-over less the policy's other chunks (sd); dashed: the aim, -0.5")
    ax.set_title("Does the return see a take-over? Each dot a run (takeover_probe.py), bars the means", fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
