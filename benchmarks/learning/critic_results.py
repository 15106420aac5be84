"""docs/RESULTS.md §3.1's blocks (issue 42, rendered by current.py): the critic's variants and the actor's data on
plug-charger against every weight 1 and the method, their instruments, the extraction gap against
retrain_probe.py's records, the paired test across seeds, and each registered prediction on the seeds it was
registered on."""

from __future__ import annotations

import statistics
from pathlib import Path

from headline import cell
from rapolicy_ray.core.stats import paired_t
from probe_results import funnel_line, probe_records, retrain_table, retrained, takeover_figure, takeover_table
from critic_predictions import AUTONOMOUS, AUTONOMOUS_W1, CRITIC, CRITIC_PREDICTIONS
from result_blocks import P, compare, mean_instrument, runs, table

#: Where §3.1's figures are written.
P_FIGURES = Path(__file__).resolve().parents[2] / "docs" / "images" / "results" / "critic"


def critic_stats(cells: dict[str, str], seeds: str) -> dict:
    """What the predictions read, from the cells' records restricted to ``seeds`` (a glob: the seeds registered)."""
    narrowed = {n: p.replace("-s*", f"-s{seeds}.json") for n, p in cells.items()}
    have = {n: runs(p) for n, p in narrowed.items()}
    done = [n for n, got in have.items() if got]
    return {"have": have, "gap": {n: mean_instrument(have[n], "critic/adv_gap_summoning") for n in done},
            "ess": {n: mean_instrument(have[n], "actor/weight_ess") for n in done},
            "ratio": {n: mean_instrument(have[n], "actor/weight_mean_operator")
                      / mean_instrument(have[n], "actor/weight_mean_own") for n in done},
            "retrain_gaps": {n: [r - o for _, o, r, _ in retrained(narrowed[n])] for n in done},
            "falls": {n: intervention_fall(have[n]) for n in done},
            "summon": {n: [g["would_summon"].get("any", 0) for g in probe_records(narrowed[n][:-5], "funnel")]
                       for n in done},
            "above": lambda a, b, k=3: (cell(have[a])[0] - cell(have[b])[0] > max(cell(have[a])[1], cell(have[b])[1])
                                        and min(len(have[a]), len(have[b])) >= k)}


def intervention_fall(got: list[dict]) -> tuple[float, float] | None:
    """The share of episodes with a take-over among those ending in the first and in the last 5 robot minutes of
    each run, averaged over the runs (the must-show: the last at most half the first)."""
    pairs = []
    for r in got:
        eps = r.get("episodes_history") or []
        end = r["robot_s"]
        first = [e["intervened"] for e in eps if e["robot_total_s"] <= 300]
        last = [e["intervened"] for e in eps if e["robot_total_s"] > end - 300]
        if first and last:
            pairs.append((statistics.mean(first), statistics.mean(last)))
    if not pairs:
        return None
    return statistics.mean(p[0] for p in pairs), statistics.mean(p[1] for p in pairs)


def paired(pairs: list[tuple[str, str]], have: dict[str, list[dict]]) -> list[str]:
    """The must-show's paired test: per seed both cells ran, A's final less B's; a one-sided t-test across seeds."""
    out = []
    for a, b in pairs:
        by_seed = {n: {r["seed"]: r["final_success"][0] for r in have.get(n, [])} for n in (a, b)}
        seeds = sorted(set(by_seed[a]) & set(by_seed[b]))
        if len(seeds) < 5:
            continue
        t, p = paired_t([by_seed[a][k] for k in seeds], [by_seed[b][k] for k in seeds])
        d = statistics.mean(by_seed[a][k] - by_seed[b][k] for k in seeds)
        out.append(f"- paired over seeds {', '.join(map(str, seeds))}: {a} less {b}, mean {d:+.1f} of 50, "
                   f"t = {t:.2f}, one-sided p = {p:.3f}")
    return [""] + out if out else []


def _weight_ratio(got: list[dict]) -> str:
    ratio = mean_instrument(got, "actor/weight_mean_operator") / mean_instrument(got, "actor/weight_mean_own")
    return f"{ratio:.2f}" if ratio == ratio else "—"


def _falls(got: list[dict]) -> str:
    f = intervention_fall(got)
    return f"{f[0]:.0%} -> {f[1]:.0%}" if f else "—"


def critic() -> list[str]:
    """Issue 42's variants on plug-charger (`state` preset, the 11/50 start, the perfect operator), registered in
    critic_jobs.txt: the cells run so far, their instruments, and each prediction once its cells have run."""
    every = critic_stats(CRITIC, "*")
    have = every["have"]
    done = [name for name, got in have.items() if got]
    if not done:
        return ["Not run yet (python benchmarks/learning/paced.py --experiment critic)."]
    extra = [("advantage sd", "critic/adv_std"), ("weight ESS", "actor/weight_ess"),
             ("A gap summoning (sd)", "critic/adv_gap_summoning"), ("w operator / w own", _weight_ratio),
             ("episodes with a take-over, first and last 5 robot min", _falls)]
    lines = table([(f"plug-charger, `state` preset, {name}", CRITIC[name]) for name in done], extra)
    # The verdicts the predictions do not already give.
    pairs = [("rapolicy", "every weight 1"), ("rapolicy, 20 actor steps", "every weight 1, 20 actor steps"),
             ("actor demo share 0.75", "every weight 1")]
    lines += [""] + compare([("plug-charger", a, CRITIC[a], b, CRITIC[b]) for a, b in pairs if a in done and b in done])
    lines += paired([("demo-actor", "every weight 1"), ("demo-actor", "rapolicy"), ("rapolicy", "every weight 1"),
                     ("actor demo share 0.75", "every weight 1"), ("actor-reset", "every weight 1"),
                     (AUTONOMOUS, "every weight 1"), (AUTONOMOUS, AUTONOMOUS_W1)],
                    have)
    ran = {n: CRITIC[n] for n in done}
    lines += retrain_table(ran) + takeover_table(ran) + funnel_line(ran)
    missing = [n for n in CRITIC if n not in done]
    if missing:
        lines += ["", f"Not run yet: {', '.join(missing)}."]
    return lines


def critic_predictions() -> list[str]:
    """Each of critic_jobs.txt's predictions, in its words, judged on the seeds it was registered on (rendered into
    the issue's notebook page: the history of how §3.1's answer was reached)."""
    rows = []
    for k, when, words, needs, seeds, held in sorted(CRITIC_PREDICTIONS, key=lambda p: p[0]):  # on its seeds
        s = critic_stats({n: CRITIC[n] for n in needs}, seeds)
        want = 5 if seeds == "[0-4]" else 3
        verdict_now = held(s) if all(len(s["have"][n]) >= want for n in needs) else None
        if verdict_now is not None or any(s["have"][n] for n in needs):
            verdict = "not judged yet: its cells lack seeds or probes" if verdict_now is None else (
                "**Held**" if verdict_now else "**Failed**")
            rows.append(f"| {k} | {when} | \"{words}\" | {verdict} |")
    return ["The predictions, each written in critic_jobs.txt before its cells ran, judged on the seeds it was "
            "registered on:", "", "| # | registered | prediction | verdict |", "| --- | --- | --- | --- |", *rows]


def _beyond(have: dict, a: str, b: str) -> float:
    """A's mean less B's, in units of the larger seed sd (above 1: A higher beyond the spread)."""
    (ma, sa, _), (mb, sb, _) = cell(have[a]), cell(have[b])
    return (ma - mb) / max(sa, sb, 1e-9)


def _above_both(name: str, at_least: float = 0.0):
    """A judge: ``name``'s mean at least ``at_least`` and above every weight 1's and hg-dagger's by more than the
    larger seed sd of each pair (the third and fourth must-shows' words)."""
    return lambda h: (cell(h[name])[0] >= at_least and _beyond(h, name, "every weight 1") > 1
                      and _beyond(h, name, "hg-dagger") > 1)


#: Issue 42's must-shows past the first setting: (where, the cells on today's code, the same setting's earlier cells
#: (older code) for reference, its predictions (the jobs file and when registered, the words, the cells judged, the
#: seeds it was registered on (a glob), how from those seeds' records), the paced.py experiment that runs its cells).
SETTINGS = {
    "critic-rel": (f"plug-charger, {P}",
                   {"demo-actor": "critic-rel/da-plug-person-s*", "every weight 1": "critic-rel/w1-plug-person-s*",
                    "hg-dagger": "critic-rel/hgdagger-plug-person-s*", "rapolicy": "critic-rel/rapolicy-plug-person-s*",
                    "actor-reset": "critic-rel/areset2-plug-person-s*", AUTONOMOUS: "critic-rel/areset3-plug-person-s*"},
                   {"rapolicy (table1_jobs.txt, older code)": "table1/plug-rapolicy-person-s*",
                    "every weight 1 (operator_jobs.txt, older code)": "operator/plug-w1-person-s*",
                    "hg-dagger (table1_jobs.txt, older code)": "table1/plug-hgdagger-person-s*"},
                   [("critic_rel_jobs.txt, session 28, 14:47",
                     "demo-actor's mean final success over seeds 0-2 is at least 47 of 50 and above both every weight "
                     "1's and hg-dagger's (the same seeds, today's code) by more than the larger seed sd of each pair. "
                     "Wrong if any fails.", ("demo-actor", "every weight 1", "hg-dagger"), "[0-2]",
                     _above_both("demo-actor", 47)),
                    ("critic_rel_jobs.txt, session 29, 17:42",
                     "rapolicy's mean over seeds 0-2 is within the seed spread of every weight 1's (w1-plug-person: "
                     "39, 43, 45) and above hg-dagger's (30, 38, 33) by more than the larger seed sd of that pair. "
                     "Wrong if either fails.", ("rapolicy", "every weight 1", "hg-dagger"), "[0-2]",
                     lambda h: abs(_beyond(h, "rapolicy", "every weight 1")) <= 1
                     and _beyond(h, "rapolicy", "hg-dagger") > 1),
                    ("critic_rel_jobs.txt, session 30, 20:35",
                     "the fixed actor-reset's mean over seeds 0-2 is at least 47 of 50 and above both every weight 1's "
                     "(w1-plug-person: 39, 43, 45) and hg-dagger's (30, 38, 33) by more than the larger seed sd of each "
                     "pair. Wrong if any fails.", ("actor-reset", "every weight 1", "hg-dagger"), "[0-2]",
                     _above_both("actor-reset", 47)),
                    ("critic_rel_jobs.txt, session 30, 21:21",
                     "areset3's mean over seeds 0-2 is at least 47 of 50 and above both every weight 1's (39, 43, 45) "
                     "and hg-dagger's (30, 38, 33) by more than the larger seed sd of each pair. Wrong if any fails.",
                     (AUTONOMOUS, "every weight 1", "hg-dagger"), "[0-2]", _above_both(AUTONOMOUS, 47))],
                   "critic-rel"),
    "critic-banana": ("pick-banana, `state` preset, catching operator",
                      {"demo-actor": "critic/da-banana-s*", "every weight 1": "critic/w1-banana-s*",
                       "hg-dagger": "critic/hgdagger-banana-s*", "actor demo share 0.75": "critic/da75-banana-s*",
                       "rapolicy": "critic/rapolicy-banana-s*", "actor-reset": "critic/areset2-banana-s*",
                       AUTONOMOUS: "critic/areset3-banana-s*"},
                      {"rapolicy (vision_jobs.txt, older code)": "vision/state-banana-s*"},
                      [("critic_jobs.txt, session 28, 15:13",
                        "demo-actor's mean final success is above both every weight 1's and hg-dagger's (the same "
                        "seeds, today's code) by more than the larger seed sd of each pair. Wrong if either fails.",
                        ("demo-actor", "every weight 1", "hg-dagger"), "[0-2]", _above_both("demo-actor")),
                       ("critic_jobs.txt, session 29, 17:42",
                        "rapolicy's mean over seeds 0-2 is within the seed spread of every weight 1's (w1-banana: 16, "
                        "14, 19). Wrong if it is above or below it beyond the spread.", ("rapolicy", "every weight 1"),
                        "[0-2]", lambda h: abs(_beyond(h, "rapolicy", "every weight 1")) <= 1),
                       ("critic_jobs.txt, session 30, 20:35",
                        "the fixed actor-reset's mean over seeds 0-2 on pick-banana is above both every weight 1's "
                        "(w1-banana: 16, 14, 19) and hg-dagger's (16, 17, 29) by more than the larger seed sd of each "
                        "pair. Wrong if either fails.", ("actor-reset", "every weight 1", "hg-dagger"), "[0-2]",
                        _above_both("actor-reset")),
                       ("critic_jobs.txt, session 30, 21:21",
                        "areset3's mean over seeds 0-2 on pick-banana is above both every weight 1's (16, 14, 19) and "
                        "hg-dagger's (16, 17, 29) by more than the larger seed sd of each pair. Wrong if either fails.",
                        (AUTONOMOUS, "every weight 1", "hg-dagger"), "[0-2]", _above_both(AUTONOMOUS)),
                       ("critic_jobs.txt, session 31, 23:38",
                        "over seeds 0-4 areset3's mean on pick-banana is above hg-dagger's by more than the larger seed "
                        "sd of the two cells. Wrong if within the spread or below.", (AUTONOMOUS, "hg-dagger"), "[0-4]",
                        lambda h: _beyond(h, AUTONOMOUS, "hg-dagger") > 1)],
                      "critic")}


def setting(name: str) -> list[str]:
    """One of SETTINGS: its cells on today's code beside the earlier ones, and each registered prediction (demo-actor's
    and the method's against every weight 1 and hg-dagger) once its cells have 3 seeds."""
    where, cells, earlier, predictions, experiment = SETTINGS[name]
    have = {n: runs(p) for n, p in cells.items()}
    if not any(have.values()):
        return [f"Not run yet (python benchmarks/learning/paced.py --experiment {experiment})."]
    rows = [(f"{where}, {n}", p) for n, p in {**cells, **earlier}.items() if runs(p)]
    return table(rows) + [""] + verdicts(predictions, cells)


def verdicts(predictions: list[tuple], cells: dict[str, str]) -> list[str]:
    """Each prediction (the jobs file and when registered, its words, the cells it judges, the seeds it was registered
    on (a glob), how it is judged from those seeds' records) in a table with held, failed or not judged yet."""
    out = []
    for registered, words, needs, seeds, judge in predictions:
        on = {n: runs(cells[n].replace("-s*", f"-s{seeds}.json")) for n in needs}
        judged = all(len(on[n]) >= (5 if seeds == "[0-4]" else 3) for n in needs)
        held = judge(on) if judged else None
        verdict = {True: "**Held**", False: "**Failed**"}.get(held, "not judged yet: its cells lack seeds or probes")
        out.append(f"| {registered} | \"{words}\" | {verdict} |")
    return ["| registered (before its cells ran) | prediction, judged on the seeds it names | verdict |",
            "| --- | --- | --- |", *out]


def figures() -> None:
    """The PNGs §3.1 links, from the probes' records: what a take-over costs the return, per cell and run."""
    cells = {f"plug, {n}": p for n, p in CRITIC.items()}
    cells.update({f"plug, person-like, {n}": p for n, p in SETTINGS["critic-rel"][1].items()})
    cells.update({f"banana, {n}": p for n, p in SETTINGS["critic-banana"][1].items()})
    takeover_figure(cells, P_FIGURES / "takeover_gaps.png")


def critic_rel() -> list[str]:
    """Issue 42's third must-show: demo-actor on the state-rel start with the person-like operator (prediction 12)."""
    return setting("critic-rel")


def critic_banana() -> list[str]:
    """Issue 42's fourth must-show: demo-actor on pick-banana with the catching operator (prediction 13)."""
    return setting("critic-banana")
