"""``rapolicy compare``: an experiment's MLflow runs as the paper's Table I, its rollout figures and group times.

Reads the runs that ``rapolicy train`` / ``rapolicy sweep`` log (tags task,
variant, seed; SPEC §6 metric names) with ``mlflow.search_runs``. Per
(task, variant, seed) the latest FINISHED run counts; runs that did not finish
are listed, not averaged. Everything written is also logged as artefacts of a
new run tagged ``kind=comparison`` in the same experiment.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np

from ..analysis.plots import bars, rolling, task_panels
from ..core.metrics import EPISODES, INTERVENTION_RATE, ROBOT_TIME, SUCCESS_RATE
from ..core.stats import ci_text

#: Rates against the two clocks of SPEC §6: (metric prefix, x label, file stem part).
CLOCKS = (("", "online minutes", "online"), (ROBOT_TIME, "robot minutes", "robot"))
RATES = ((SUCCESS_RATE, "success rate (no intervention)", "success"),
         (INTERVENTION_RATE, "intervention rate", "intervention"))


def load_runs(uri: str, experiment: str, sweep_id: str | None = None):
    """(latest FINISHED run per (task, variant, seed), the runs left out) as DataFrames."""
    import mlflow
    from mlflow.tracking import MlflowClient

    from ..core.choices import unknown

    if MlflowClient(uri).get_experiment_by_name(experiment) is None:
        raise unknown("experiment", experiment, [e.name for e in MlflowClient(uri).search_experiments()])
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(experiment_names=[experiment],
                              filter_string=f"tags.sweep_id = '{sweep_id}'" if sweep_id else "")
    for col in ("tags.task", "tags.variant", "tags.seed", "tags.kind", "tags.error"):
        if col not in runs:
            runs[col] = None
    runs = runs[runs["tags.task"].notna() & runs["tags.variant"].notna() & (runs["tags.kind"] != "comparison")]
    finished = runs[runs["status"] == "FINISHED"].sort_values("start_time")
    latest = finished.drop_duplicates(["tags.task", "tags.variant", "tags.seed"], keep="last")
    if latest.empty:
        raise ValueError(f"experiment {experiment!r} at {uri} has no FINISHED runs tagged task and variant"
                         + (f" in sweep {sweep_id!r}" if sweep_id else ""))
    left_out = runs[~runs["run_id"].isin(latest["run_id"])]
    return latest, left_out


def ordered(names, order) -> list[str]:
    """``names`` in the order of ``order`` (SPEC order of tasks and variants), others after, sorted."""
    names, order = set(names), list(dict.fromkeys(order))  # a name listed twice in ``order`` comes once
    return [n for n in order if n in names] + sorted(names - set(order))


def mean_std(values) -> tuple[float, float]:
    """Mean and sample std (ddof=1: seeds are a sample of seeds); std 0 for one value."""
    v = np.asarray(values, float)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else 0.0


def success_cell(pairs: list[tuple[int, int]]) -> str:
    """``mean ± std% (n/N, ...; 95% CI lo-hi%)`` over seeds, the Wilson interval of the pooled trials;
    one seed: ``rate% (n/N; 95% CI lo-hi%)``."""
    m, sd = mean_std([s / n for s, n in pairs])
    counts = ", ".join(f"{s}/{n}" for s, n in pairs)
    ci = ci_text(sum(s for s, _ in pairs), sum(n for _, n in pairs))
    spread = f"{100 * m:.0f}%" if len(pairs) == 1 else f"{100 * m:.0f} ± {100 * sd:.0f}%"
    return f"{spread} ({counts}; 95% CI {ci})"


def _pairs(df, prefix: str = "eval/") -> list[tuple[int, int]]:
    """(successes, trials) per run, by seed; runs logged before eval/successes existed are skipped."""
    s, n = f"metrics.{prefix}successes", f"metrics.{prefix}trials"
    if s not in df or n not in df:
        return []
    df = df.dropna(subset=[s, n]).sort_values("tags.seed", key=lambda c: c.astype(int))
    return [(int(a), int(b)) for a, b in zip(df[s], df[n])]


def final_table(runs, tasks: list[str], variants: list[str]) -> str:
    """Markdown: a row per task, a column per variant (and the SFT start, unless variant sft is one)."""
    sft_col = "sft" not in variants
    head = ["task"] + (["SFT start"] if sft_col else []) + variants
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for task in tasks:
        t = runs[runs["tags.task"] == task]
        row = [task]
        if sft_col:
            sft = _pairs(t, "eval/sft_")
            # Every run of a task evaluates the same SFT start with the same seeds: one n/N.
            row.append(success_cell([max(set(sft), key=sft.count)]) if sft else "–")
        for v in variants:
            pairs = _pairs(t[t["tags.variant"] == v])
            row.append(success_cell(pairs) if pairs else "–")
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def history(client, run_id: str, key: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of one metric, by step."""
    h = sorted(client.get_metric_history(run_id, key), key=lambda m: m.step)
    return np.array([m.step for m in h], float), np.array([m.value for m in h], float)


def smoothed_rate(client, run_id: str, prefix: str, key: str, window: int) -> tuple[np.ndarray, np.ndarray]:
    """(minutes, rate): the per-interval rate as an episode-weighted mean over the last ``window`` intervals.

    One logging interval holds a few episodes at most; weighting by the
    episodes of each interval (from the cumulative ``rollout/episodes``) makes
    it the rate over those episodes, as plots.rollout_curves' rolling window is.
    """
    x, rate = history(client, run_id, prefix + key)
    ex, cum = history(client, run_id, prefix + EPISODES)
    n = np.diff(np.insert(cum, 0, 0.0)) if len(cum) == len(x) and np.array_equal(ex, x) else np.ones_like(x)
    # Both rolling means divide by the same count: their ratio is the episode-weighted mean.
    return x / 60.0, rolling(rate * n, window) / np.maximum(rolling(n, window), 1e-9)


def mean_over_seeds(series: list[tuple[np.ndarray, np.ndarray]], points: int = 100):
    """(grid, mean) on a common grid; each seed counts only inside its own time range."""
    series = [(x, y) for x, y in series if len(x)]
    if not series:
        return np.zeros(0), np.zeros(0)
    grid = np.linspace(min(x[0] for x, _ in series), max(x[-1] for x, _ in series), points)
    ys = np.array([np.interp(grid, x, y, left=np.nan, right=np.nan) for x, y in series])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # grid points no seed covers stay NaN (not drawn)
        return grid, np.nanmean(ys, axis=0)


def rate_figures(client, runs, tasks, variants, out: Path, window: int) -> list[Path]:
    """Four PNGs: success and intervention rate against online and robot minutes; a panel per task."""
    paths = []
    for prefix, xlabel, clock in CLOCKS:
        for key, ylabel, name in RATES:
            curves = {}
            for task in tasks:
                curves[task] = {}
                for v in variants:
                    sel = runs[(runs["tags.task"] == task) & (runs["tags.variant"] == v)]
                    x, y = mean_over_seeds([smoothed_rate(client, r, prefix, key, window) for r in sel["run_id"]])
                    if len(x):
                        curves[task][v] = (x, y)
            title = f"{ylabel}: mean over seeds, rolling {window} log intervals"
            paths.append(task_panels(curves, out / f"{name}_vs_{clock}_minutes.png", xlabel, ylabel, title))
    return paths


def group_times(client, runs, tasks, variants, out: Path) -> tuple[str, Path | None, dict]:
    """Markdown of mean update-group time (s) per task and variant (mean ± std over seeds), a bar PNG, and
    the means themselves as ``{(task, variant): seconds}`` (the mean over runs of each run's mean)."""
    per_run = {r: history(client, r, "time/group_s")[1] for r in runs["run_id"]}
    lines = ["| variant | " + " | ".join(tasks) + " | all |", "|" + " --- |" * (len(tasks) + 2)]
    overall, by_cell = {}, {}
    for v in variants:
        if not any(len(per_run[r]) for r in runs[runs["tags.variant"] == v]["run_id"]):
            continue  # no update groups at all (the sft variant): no row of dashes
        row = [v]
        for task in tasks + [None]:
            sel = runs[(runs["tags.variant"] == v) & ((runs["tags.task"] == task) if task else True)]
            means = [per_run[r].mean() for r in sel["run_id"] if len(per_run[r])]
            m, sd = mean_std(means) if means else (0.0, 0.0)
            row.append("–" if not means else f"{m:.3f}" if len(means) == 1 else f"{m:.3f} ± {sd:.3f}")
            if means:
                by_cell[(task, v)] = m
            if task is None and means:
                overall[v] = mean_std(means)
        lines.append("| " + " | ".join(row) + " |")
    png = bars(overall, out / "group_time.png", "mean time/group_s (s)", "update-group time") if overall else None
    return "\n".join(lines), png, {k: v for k, v in by_cell.items() if k[0] is not None}


def select(runs, tasks: tuple[str, ...] = (), variants: tuple[str, ...] = ()):
    """Only the runs of these tasks and variants (empty: all); a name with no run is an error naming those there."""
    from ..core.choices import unknown

    for col, wanted in (("tags.task", tasks), ("tags.variant", variants)):
        there = sorted(set(runs[col]))
        for name in wanted:
            if name not in there:
                raise unknown(col.split(".")[1], name, there)
        if wanted:
            runs = runs[runs[col].isin(wanted)]
    return runs


def compare(experiment: str, uri: str, out, *, sweep_id: str | None = None, window: int = 5,
            tasks: tuple[str, ...] = (), variants: tuple[str, ...] = (), log=print) -> dict:
    """Table, figures and group times of ``experiment``; also the artefacts of a new comparison run.

    ``tasks`` / ``variants``: compare only these (e.g. the paper's ablation figure: one task, the
    method and its ablations), in the order given.
    """
    from mlflow.tracking import MlflowClient

    from ..config.variants import VARIANTS
    from ..envs import TASKS
    from .tracking import Tracker

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    runs, left_out = load_runs(uri, experiment, sweep_id)
    if tasks or variants:
        runs = select(runs, tasks, variants)
        left_out = left_out[left_out["tags.task"].isin(set(runs["tags.task"]))
                            & left_out["tags.variant"].isin(set(runs["tags.variant"]))]
    tasks = list(tasks) or ordered(runs["tags.task"], list(TASKS))
    variants = list(variants) or ordered(runs["tags.variant"], list(VARIANTS))
    log(f"compare: {len(runs)} runs of {experiment!r}: tasks {', '.join(tasks)}; variants {', '.join(variants)}")
    client = MlflowClient(uri)
    figures = rate_figures(client, runs, tasks, variants, out, window)
    times_md, times_png, times = group_times(client, runs, tasks, variants, out)
    table = final_table(runs, tasks, variants)
    md = out / "comparison.md"
    md.write_text(_markdown(experiment, table, times_md, runs, left_out))
    paths = [md, *figures] + ([times_png] if times_png else [])
    tracker = Tracker(uri, experiment, f"comparison-{int(time.time())}",
                      tags={"kind": "comparison", "compared_sweep_id": sweep_id or "all"})
    tracker.params({"runs": len(runs), "tasks": ",".join(tasks), "variants": ",".join(variants), "window": window})
    for p in paths:
        tracker.artifact(p)
    tracker.finish()
    log(f"compare: wrote {len(paths)} files to {out}; MLflow comparison run {tracker.run_id}")
    return {"table": table, "group_times": times_md, "group_seconds": times, "paths": paths, "run_id": tracker.run_id,
            "runs": len(runs)}


def _markdown(experiment: str, table: str, times_md: str, runs, left_out) -> str:
    seeds = runs.groupby(["tags.task", "tags.variant"]).size()
    parts = [f"# Comparison: {experiment}", "",
             ("Final evaluation success (exploration noise off): mean ± std over seeds (std with ddof=1), "
              "then n/N per seed in seed order."), "", table, "",
             f"Seeds per cell: {seeds.min()} to {seeds.max()}.", "",
             "## Update-group time (`time/group_s`, s)", "",
             "Mean over a run's groups, then mean ± std (ddof=1) over runs.", "", times_md, ""]
    if len(left_out):
        parts += ["## Runs left out", "", "Not FINISHED, or superseded by a later run of the same cell.", ""]
        for _, r in left_out.iterrows():
            why = r["tags.error"] if isinstance(r["tags.error"], str) else (
                "superseded" if r["status"] == "FINISHED" else "no error recorded")
            parts.append(f"- {r['tags.task']}/{r['tags.variant']}/seed{r['tags.seed']} ({r['status']}, run "
                         f"{r['run_id'][:8]}): {why}")
        parts.append("")
    return "\n".join(parts)
