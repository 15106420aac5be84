"""docs/RESULTS.md §3.1's plug-charger cells (issue 42) and the predictions critic_jobs.txt registered on them: each
with its number there, when it was registered, its words, the cells it needs, the seeds it was registered on, and
how it is judged from those cells' statistics (critic_results.critic_stats)."""

from __future__ import annotations

import statistics

from headline import cell
from rapolicy_ray.core.stats import paired_t
from probe_results import probe_records
from result_blocks import runs

#: The cell of prediction 22: the reset whose fresh weights were drawn before the statistics' refit.
DEFECT = "actor-reset, weights drawn before the refit (a defect)"
#: The cell of predictions 27-28: the fixed reset with the fastest set autonomous and the SFT demos in the replay.
AUTONOMOUS = "actor-reset, fastest-autonomous, offline demos"
#: Predictions 32-33's cells: areset3 with every weight 1, and with a critic that prices the take-over (cost 10).
AUTONOMOUS_W1, AUTONOMOUS_COST = f"{AUTONOMOUS}, every weight 1", f"{AUTONOMOUS}, takeover-cost-own, cost 10"
CRITIC = {"takeover-cost": "critic/tc-plug-s*", "takeover-cost, batch-std": "critic/tcstd-plug-s*",
          "takeover-cost-own": "critic/tcown-plug-s*", "every weight 1": "critic/w1-plug-s*",
          "rapolicy": "critic/rapolicy-plug-s*", "rapolicy, 20 actor steps": "critic/au20-plug-s*",
          "every weight 1, 20 actor steps": "critic/w1au20-plug-s*", "demo-actor": "critic/da-plug-s*",
          "demo-actor, every weight 1": "critic/w1da-plug-s*", "actor demo share 0.75": "critic/da75-plug-s*",
          "takeover-cost-own, cost 3": "critic/tcown3-plug-s*", "takeover-cost-own, cost 10": "critic/tcown10-plug-s*",
          "takeover-cost-own, cost 10, sigma 0.05": "critic/tcown10s05-plug-s*",
          "every weight 1, sigma 0.05": "critic/w1s05-plug-s*",
          DEFECT: "critic/areset-plug-s*",
          "actor-reset": "critic/areset2-plug-s*", AUTONOMOUS: "critic/areset3-plug-s*",
          AUTONOMOUS_W1: "critic/areset3w1-plug-s*", AUTONOMOUS_COST: "critic/areset3tc10-plug-s*"}


def _prediction_14(s: dict) -> bool | None:
    """pick-banana: the 0.75 share above demo-actor beyond the larger seed sd; plug-charger (``s``, seeds 0-2): not
    below it beyond the spread. None until the pick-banana cells have their three seeds."""
    a, b = runs("critic/da75-banana-s[0-2].json"), runs("critic/da-banana-s[0-2].json")
    if min(len(a), len(b)) < 3:
        return None
    (ma, sa, _), (mb, sb, _) = cell(a), cell(b)
    return ma - mb > max(sa, sb) and not s["above"]("demo-actor", "actor demo share 0.75")


def _prediction_18(s: dict) -> bool | None:
    """Fewer would-be take-overs (stage_funnel.py records) and a higher final success, each beyond the seed spread;
    None until both cells' final policies have their funnel records."""
    a, b = s["summon"]["takeover-cost-own, cost 10, sigma 0.05"], s["summon"]["every weight 1, sigma 0.05"]
    if min(len(a), len(b)) < 3:
        return None
    fewer = statistics.mean(b) - statistics.mean(a) > max(statistics.stdev(a), statistics.stdev(b))
    return fewer and s["above"]("takeover-cost-own, cost 10, sigma 0.05", "every weight 1, sigma 0.05")


def _prediction_33(s: dict) -> bool | None:
    """A mean of at least 45 and takeover_probe.py's A gap at or below -0.5 sd (mean over the runs); None until every
    run has its probe record."""
    gaps = [g["adv_gap"] for g in probe_records(CRITIC[AUTONOMOUS_COST].replace("-s*", "-s[0-2]"), "takeover")]
    if len(gaps) < 3:
        return None
    return cell(s["have"][AUTONOMOUS_COST])[0] >= 45 and statistics.mean(gaps) <= -0.5


def _paired_win(s: dict, name: str) -> bool:
    """The second must-show: a mean of at least 45, at least 5 above every weight 1 at paired p < 0.05."""
    a, b = ({r["seed"]: r["final_success"][0] for r in s["have"][n]} for n in (name, "every weight 1"))
    seeds = sorted(set(a) & set(b))
    _, p = paired_t([a[k] for k in seeds], [b[k] for k in seeds])
    return statistics.mean(a.values()) >= 45 and statistics.mean(a[k] - b[k] for k in seeds) >= 5 and p < 0.05


#: critic_jobs.txt's predictions: (its number there, when registered, its words, the cells it needs, the seeds it was
#: registered on (a glob), held from the cells' statistics on those seeds).
CRITIC_PREDICTIONS = [
    (1, "session 27", "takeover-cost's critic/adv_gap_summoning, the mean A of the policy's own chunks that summon the "
     "operator within two chunks less the rest's, in sds of A, over each run's last third, averages at or below -0.5 "
     "over its seeds, and rapolicy's (no cost) above -0.2. Wrong if takeover-cost's mean is above -0.5.",
     ("takeover-cost",), "[0-2]", lambda s: s["gap"]["takeover-cost"] <= -0.5),
    (2, "session 27", "takeover-cost's mean final success is above every weight 1's by more than the larger seed sd of "
     "the two cells. Wrong if it is within the seed spread or below.", ("takeover-cost", "every weight 1"), "[0-2]",
     lambda s: s["above"]("takeover-cost", "every weight 1")),
    (3, "session 27", "takeover-cost's mean is above rapolicy's (the same seeds, today's code) by more than the larger "
     "seed sd. Wrong otherwise.", ("takeover-cost", "rapolicy"), "[0-2]",
     lambda s: s["above"]("takeover-cost", "rapolicy")),
    (4, "session 27, 11:44", "tcstd's mean final success is above every weight 1's by more than the larger seed sd, and "
     "its weight ESS (last third, mean over seeds) is between 0.3 and 0.9. Wrong if either fails.",
     ("takeover-cost, batch-std", "every weight 1"), "[0-2]",
     lambda s: s["above"]("takeover-cost, batch-std", "every weight 1")
     and 0.3 <= s["ess"]["takeover-cost, batch-std"] <= 0.9),
    (5, "session 27, 11:51", "tcown's mean final success is above every weight 1's by more than the larger seed sd, its "
     "A gap summoning at or below -0.5, and its w operator / w own above 1.0. Wrong if any fails.",
     ("takeover-cost-own", "every weight 1"), "[0-2]", lambda s: s["above"]("takeover-cost-own", "every weight 1")
     and s["gap"]["takeover-cost-own"] <= -0.5 and s["ratio"]["takeover-cost-own"] > 1.0),
    (6, "session 27, 13:05", "rapolicy with 20 actor steps a group ends above rapolicy's 5 (rapolicy-plug) by more than the "
     "larger seed sd.", ("rapolicy, 20 actor steps", "rapolicy"), "[0-2]",
     lambda s: s["above"]("rapolicy, 20 actor steps", "rapolicy")),
    (7, "session 27, 13:05", "every weight 1 with 20 likewise above every weight 1 with 5 (w1-plug). Wrong where not.",
     ("every weight 1, 20 actor steps", "every weight 1"), "[0-2]",
     lambda s: s["above"]("every weight 1, 20 actor steps", "every weight 1")),
    (8, "session 28, 14:25", "demo-actor's mean final success over seeds 0-4 is above rapolicy's (seeds 0-4) by more "
     "than the larger seed sd of the two cells. Wrong otherwise.", ("demo-actor", "rapolicy"), "[0-4]",
     lambda s: s["above"]("demo-actor", "rapolicy", 5)),
    (9, "session 28, 14:25", "demo-actor's mean over seeds 0-4 is above every weight 1's (seeds 0-4) by more than the "
     "larger seed sd. Wrong otherwise.", ("demo-actor", "every weight 1"), "[0-4]",
     lambda s: s["above"]("demo-actor", "every weight 1", 5)),
    (10, "session 28, 14:25", "demo-actor's mean over seeds 0-2 is above demo-actor with every weight 1 (w1da, seeds "
     "0-2) by more than the larger seed sd. Wrong otherwise.", ("demo-actor", "demo-actor, every weight 1"), "[0-2]",
     lambda s: s["above"]("demo-actor", "demo-actor, every weight 1")),
    (14, "session 28, 15:51", "with actor_demo_share 0.75, pick-banana's mean is above demo-actor's (da-banana) by more "
     "than the larger seed sd, and plug-charger's mean is not below demo-actor's seeds 0-2 (da-plug: 42, 42, 45) by "
     "more than the larger seed sd. Wrong if either fails.", ("actor demo share 0.75", "demo-actor"), "[0-2]",
     _prediction_14),
    (11, "session 28, 14:25", "on at least 4 of demo-actor's 5 runs the online final is within 5 of 50 of a fresh actor "
     "retrained offline on that run's demo rows (retrain_probe.py RUN SFT --rows demo). Wrong otherwise.",
     ("demo-actor",), "[0-4]", lambda s: sum(abs(g) <= 5 for g in s["retrain_gaps"]["demo-actor"]) >= 4
     if len(s["retrain_gaps"]["demo-actor"]) >= 5 else None),
    (15, "session 29, 17:11", "tcown3 (takeover-cost-own, cost 3) and tcown10 (cost 10) each average an A gap summoning at "
     "or below -0.5 over their seeds. Wrong if either is above -0.5.",
     ("takeover-cost-own, cost 3", "takeover-cost-own, cost 10"), "[0-2]",
     lambda s: s["gap"]["takeover-cost-own, cost 3"] <= -0.5 and s["gap"]["takeover-cost-own, cost 10"] <= -0.5),
    (16, "session 29, 17:11", "tcown3's or tcown10's mean final success is above every weight 1's seeds 0-2 (w1-plug: 41, "
     "39, 38) by more than the larger seed sd of the pair. Wrong if neither is.",
     ("takeover-cost-own, cost 3", "takeover-cost-own, cost 10", "every weight 1"), "[0-2]",
     lambda s: s["above"]("takeover-cost-own, cost 3", "every weight 1")
     or s["above"]("takeover-cost-own, cost 10", "every weight 1")),
    (17, "session 29, 17:11", "in tcown10 the share of episodes with a take-over in the last 5 robot minutes is at most "
     "60% of the first 5's (mean over seeds; every cell so far: 75-100%). Wrong if above.",
     ("takeover-cost-own, cost 10",), "[0-2]",
     lambda s: s["falls"]["takeover-cost-own, cost 10"][1] <= 0.6 * s["falls"]["takeover-cost-own, cost 10"][0]),
    (18, "session 29, 17:30", "at sigma 0.05 tcown10's final policies would summon the operator (stage_funnel.py, no "
     "operator) in fewer evaluation episodes than every weight 1's at 0.05 by more than the larger seed sd, and "
     "tcown10's mean final success is above every weight 1's at 0.05 by more than the larger seed sd. Wrong if either "
     "fails.", ("takeover-cost-own, cost 10, sigma 0.05", "every weight 1, sigma 0.05"), "[0-2]", _prediction_18),
    (21, "session 29, 17:50", "over seeds 0-4 the 0.75 share's mean is at least 45 of 50 and above every weight 1's "
     "(seeds 0-4) by at least 5 of 50 with a one-sided paired t-test p < 0.05. Wrong if any fails.",
     ("actor demo share 0.75", "every weight 1"), "[0-4]", lambda s: _paired_win(s, "actor demo share 0.75")),
    (22, "session 29, 18:18", "actor-reset's mean over seeds 0-2 is at least 45 of 50 and above demo-actor's seeds 0-2 "
     "(da-plug: 42, 42, 45) by more than the larger seed sd of the two. Wrong if either fails.",
     (DEFECT, "demo-actor"), "[0-2]", lambda s: cell(s["have"][DEFECT])[0] >= 45 and s["above"](DEFECT, "demo-actor")),
    (23, "session 30, 20:24", "over seeds 0-4 the fixed actor-reset's mean is at least 45 of 50 and above every weight "
     "1's by at least 5 with a one-sided paired t-test p < 0.05. Wrong if any fails.",
     ("actor-reset", "every weight 1"), "[0-4]", lambda s: _paired_win(s, "actor-reset")),
    (24, "session 30, 20:24", "over seeds 0-4 the fixed actor-reset's mean is above demo-actor's (da-plug: 42, 42, 45, "
     "40, 30) by more than the larger seed sd of the two. Wrong otherwise.", ("actor-reset", "demo-actor"), "[0-4]",
     lambda s: s["above"]("actor-reset", "demo-actor", 5)),
    (27, "session 30, 20:54", "over seeds 0-4 areset3's mean is at least 45 of 50 and above every weight 1's (41, 39, "
     "38, 31, 38) by at least 5 with a one-sided paired t-test p < 0.05. Wrong if any fails.",
     (AUTONOMOUS, "every weight 1"), "[0-4]", lambda s: _paired_win(s, AUTONOMOUS)),
    (28, "session 30, 20:54", "areset3's lowest seed is at least 40 of 50 (the fixed reset's lowest: 21). Wrong if below.",
     (AUTONOMOUS,), "[0-4]", lambda s: min(r["final_success"][0] for r in s["have"][AUTONOMOUS]) >= 40),
    (32, "session 31, 23:48", "areset3 with every weight 1 (beta 1e6) over seeds 0-4 is within the seed spread of "
     "areset3's mean (47.8 +- 1.1). Wrong if areset3's mean is above it by more than the larger seed sd (the weights "
     "earn) or below it by more (the weights cost).", (AUTONOMOUS, AUTONOMOUS_W1), "[0-4]",
     lambda s: not s["above"](AUTONOMOUS, AUTONOMOUS_W1, 5) and not s["above"](AUTONOMOUS_W1, AUTONOMOUS, 5)),
    (33, "session 31, 23:48", "areset3 with takeover-cost-own at cost 10 ends at a mean of at least 45 over seeds 0-2, "
     "and takeover_probe.py's A gap on its final replays (mean over its runs) is at or below -0.5 sd. Wrong if either "
     "fails.", (AUTONOMOUS_COST,), "[0-2]", _prediction_33)]
