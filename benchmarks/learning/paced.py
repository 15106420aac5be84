"""The paced comparisons of the notebook sections 6-8 (issue 11): run what is missing, then render.

    python benchmarks/learning/paced.py                        # every experiment: rapolicy sweep --jobs, then tables
    python benchmarks/learning/paced.py --experiment clip      # one of them (EXPERIMENTS below)
    python benchmarks/learning/paced.py --render-only

Every run is on the paced robot clock (SPEC §8, 2 robot seconds per update
group unless its line says otherwise), 30 robot minutes, the experiment's preset
(state, unless a line names another), the shared 10-demo SFT start of its task
(e.g. runs/results/starts/state/<task>/policy, made by `rapolicy sft --preset state` if
absent), 50 unseen evaluation trials. The job file (paced_jobs.txt, ...) fixes
the cells and seeds before any result is seen; a cell's name minus its "-sN"
suffix is its row in the table.
"""

from __future__ import annotations

import argparse
import fnmatch
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np

from rapolicy_ray.core.stats import ci_text

import records
from experiments import EXPERIMENTS, Experiment

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
RESULTS = ROOT / "docs" / "notebook" / "results-sessions-1-25.md"  # the notebook holds the history's blocks


def jobs(exp: Experiment) -> list[tuple[str, str, int]]:
    out = []
    for line in (HERE / exp.jobs).read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, task, seed = line.split()[:3]
            out.append((name, task, int(seed)))
    return out


def run_missing(exp: Experiment, concurrent: int = 2, cells: str | None = None) -> None:
    """The cells with neither a run nor a record, through the package's runner; first the SFT starts they need."""
    missing = {t for name, t, _ in jobs(exp) if (cells is None or fnmatch.fnmatchcase(name, cells))
               and not records.path_of(exp.name, name).exists()
               and not (ROOT / exp.runs / name / "run" / "summary.json").exists()}
    for sft, sft_preset in ((exp.sft, exp.sft_preset), *exp.more_starts):
        for task in sorted(missing):
            if not (ROOT / sft / task / "policy").exists():
                extra = dict(exp.sft_args).get(task, ("--trials", "50"))
                subprocess.run([str(ROOT / ".venv/bin/rapolicy"), "sft", "--task", task, "--preset", sft_preset,
                                "--run-dir", f"{sft}/{task}", "--quiet", *extra], cwd=ROOT, check=True)
    if not missing:
        return
    # The package's runner (rapolicy sweep --jobs): the state preset unless a line names another, the experiment's
    # SFT starts, two cells at once unless told, each finished cell's record written where the renderers read it.
    subprocess.run([str(ROOT / ".venv/bin/rapolicy"), "sweep", "--jobs", str(HERE / exp.jobs), "--preset", "state",
                    "--robot-minutes", str(exp.robot_minutes), "--budget-minutes", str(max(90, 3 * exp.robot_minutes)),
                    "--run-root", str(ROOT / exp.runs), "--starts", str(ROOT / exp.sft),
                    "--records", str(records.RECORDS), "--experiment", exp.name, "--concurrent", str(concurrent),
                    *(("--cells", cells) if cells else ())], cwd=ROOT, check=True)


def row_of(name: str) -> str:
    return re.sub(r"-s\d+$", "", name)


def load(exp: Experiment) -> dict[str, dict]:
    """The finished cells of ``exp``: from their run directories, else from their records (records.py)."""
    from instrument_table import run_instruments

    out = {}
    for name, task, seed in jobs(exp):
        got = records.load_run(exp.name, name, ROOT / exp.runs / name / "run", run_instruments)
        if got is not None:
            out[name] = {**got, "row": row_of(name), "task": task}
    return out


def window_rate(history: list[dict], lo_min: float, hi_min: float, key: str = "intervened") -> float:
    """Share of the episodes that ended between robot minutes lo and hi with ``key`` true."""
    eps = [h for h in history if lo_min * 60 <= h["robot_total_s"] < hi_min * 60]
    return float(np.mean([bool(h[key]) for h in eps])) if eps else float("nan")


def first_last_rates(runs: list[dict]) -> tuple[float, float]:
    """The intervention rate of the first and of the last five robot minutes, mean over ``runs`` (one cell's seeds)."""
    robot = np.mean([r["robot_s"] for r in runs]) / 60
    return (float(np.nanmean([window_rate(r["episodes_history"], 0, 5) for r in runs])),
            float(np.nanmean([window_rate(r["episodes_history"], robot - 5, robot + 1) for r in runs])))


def table(runs: dict[str, dict]) -> str:
    rows: dict[str, list[dict]] = {}
    for r in runs.values():
        rows.setdefault(r["row"], []).append(r)
    lines = ["| cell | task | seeds | final successes / 50 (per seed) | mean | 95% CI (pooled) | SFT | groups | "
             "robot min | take-overs | IR first 5 min | IR last 5 min |", "|" + " --- |" * 12]
    for row, rs in rows.items():
        rs = sorted(rs, key=lambda r: r["seed"])
        finals = [r["final_success"][0] for r in rs]
        robot = np.mean([r["robot_s"] for r in rs]) / 60
        first, last = first_last_rates(rs)
        trials = sum(r["final_success"][1] for r in rs)
        # Sequential runs before session 12 kept no per-episode take-overs in their history: "—" there.
        known = all("takeovers" in h for r in rs for h in r["episodes_history"])
        takeovers = (f"{np.mean([sum(len(h['takeovers']) for h in r['episodes_history']) for r in rs]):.0f}"
                     if known else "—")
        lines.append(f"| {row} | {rs[0]['task']} | {','.join(str(r['seed']) for r in rs)} | "
                     f"{', '.join(map(str, finals))} | {np.mean(finals):.1f} | {ci_text(sum(finals), trials)} | "
                     f"{rs[0]['sft_success'][0]} | {np.mean([r['groups'] for r in rs]):.0f} | {robot:.1f} | "
                     f"{takeovers} | {first:.0%} | {last:.0%} |")
    return "\n".join(lines)


#: The panels of the intervention figure: a title and which rows (cell names) it draws.
PANELS = (("three seeds each", lambda row, n: n >= 3 and "person" not in row),
          ("person-like and poor operators", lambda row, n: "person" in row or "poor" in row),
          ("exploration noise, one seed", lambda row, n: n == 1 and row.startswith("plug") and "sigma" in row),
          ("operator rule, one seed", lambda row, n: n == 1 and any(k in row for k in ("mt1", "slowop", "-rh"))))
#: Table I's panels: one per task, by the cell name's prefix.
TASK_PANELS = tuple((task, lambda row, n, p=prefix: row.startswith(p)) for task, prefix in (
    ("plug-charger", "plug-"), ("pick-banana", "banana-"), ("stack-blocks", "stack-"), ("wipe-whiteboard", "wipe-")))


def curves(runs: dict[str, dict], path: Path, key: str = "intervened", what: str = "intervention rate",
           all_panels=PANELS) -> Path:
    """``key``'s rate (intervention; success without take-over) against robot minutes, one line per cell (mean
    over its seeds, bins of 2 robot minutes, 8 in runs past 40), in those of ``all_panels`` some cell falls in."""
    from rapolicy_ray.analysis.plots import pyplot

    plt = pyplot()
    longest = max(r["robot_s"] for r in runs.values()) / 60
    width = 2.0 if longest <= 40 else 8.0  # bins of 2 robot minutes in a 30-minute run, 8 in a 120-minute one
    bins = np.arange(0, np.floor(longest) + 1e-9, width)  # an episode ending past the budget is in no bin
    by_row = {row: [r for r in runs.values() if r["row"] == row] for row in sorted({r["row"] for r in runs.values()})}
    # Only the panels some cell of this experiment falls in.
    panels = [(t, keep) for t, keep in all_panels if any(keep(row, len(rs)) for row, rs in by_row.items())]
    panels = panels or all_panels[:1]
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 4.0), squeeze=False)
    for ax, (title, keep) in zip(axes[0], panels):
        for row, rs in by_row.items():
            if not keep(row, len(rs)):
                continue
            ys = np.array([[window_rate(r["episodes_history"], lo, lo + width, key) for lo in bins[:-1]] for r in rs])
            # A bin no seed's episode ended in stays empty (NaN), drawn as a gap.
            mean = np.array([np.nanmean(col) if np.isfinite(col).any() else np.nan for col in ys.T])
            ax.plot(bins[:-1] + width / 2, mean, marker="o", ms=3, label=f"{row} ({len(rs)})")
        ax.set_title(f"{what}: {title}", fontsize=9)
        ax.set_xlabel("robot minutes (paced clock)")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def eval_curves(runs: dict[str, dict], path: Path) -> Path | None:
    """Noise-free success (periodic evaluation, 20 trials) against robot minutes, mean over each cell's seeds."""
    from rapolicy_ray.analysis.plots import pyplot

    cells: dict[str, list[list[dict]]] = {}
    for r in runs.values():
        if r.get("periodic_eval"):
            cells.setdefault(r["row"], []).append(r["periodic_eval"])
    if not cells:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    colours = plt.get_cmap("tab20").colors  # ten colours repeat past ten cells; a task's cells share a line style
    tasks = sorted({r["task"] for r in runs.values()})
    for i, (row, seeds) in enumerate(sorted(cells.items())):
        n = min(len(s) for s in seeds)
        x = np.mean([[p["robot_s"] / 60 for p in s[:n]] for s in seeds], axis=0)
        y = np.mean([[p["successes"] / p["trials"] for p in s[:n]] for s in seeds], axis=0)
        task = next(r["task"] for r in runs.values() if r["row"] == row)
        ax.plot(x, y, marker="o", ms=3, color=colours[i % len(colours)],
                linestyle=("-", "--", ":", "-.")[tasks.index(task) % 4], label=f"{row} ({len(seeds)})")
    ax.set_xlabel("robot minutes (paced clock)")
    trials = next(iter(cells.values()))[0][0]["trials"]
    ax.set_ylabel(f"success, no exploration noise ({trials} trials)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def render(exp: Experiment, runs: dict[str, dict]) -> None:
    """The generated block of ``exp`` from ``runs``; rows of cells with neither a run nor a record are kept as
    last rendered (and then so are the figures, which need every cell's episodes), and the block says which."""
    from instrument_table import instrument_table

    text = RESULTS.read_text()
    old = text[text.index(exp.begin):text.index(exp.end)] if exp.begin in text else ""
    old_tables = records.table_rows(old) + [{}, {}]
    order = list(dict.fromkeys(row_of(name) for name, _, _ in jobs(exp)))
    fresh = table(runs)
    # A row re-rendered from other seeds than it was (its earlier runs gone) keeps its earlier line beside it.
    earlier = records.earlier_rows(records.table_rows(fresh)[0], old_tables[0])
    main_table, kept = records.merge(fresh, old_tables[0], order, earlier)
    inst_table, _ = records.merge(instrument_table(runs, ROOT / exp.runs), old_tables[1], order, earlier)
    block = [exp.begin, "", main_table, "", "Instruments (mean over each cell's seeds of the last third of the run; "
             "w: mean advantage weight on rows of that kind; spread z: std of F(s, z) over z):", "", inst_table, ""]
    if kept:
        block += [f"Rows kept as last rendered (their runs are neither on this machine nor in "
                  f"benchmarks/learning/records/{exp.name}/): {', '.join(kept)}. The figures are that rendering's.",
                  ""]
        block += [line for line in old.splitlines() if line.startswith("![")]
    else:
        block += [f"![{p.stem}](../images/results/{exp.name}/{p.name})" for p in figures(exp, runs)]
    block += ["", exp.end]
    records.write_block(RESULTS, exp.begin, exp.end, "\n".join(block))
    print(main_table)


def figures(exp: Experiment, runs: dict[str, dict]) -> list[Path]:
    images = exp.images
    images.mkdir(parents=True, exist_ok=True)
    panels = TASK_PANELS if exp.panels_by_task else PANELS
    figs = [curves(runs, images / "intervention_curves.png", all_panels=panels),
            curves(runs, images / "autonomous_success_curves.png", "autonomous", "rollout success without take-over",
                   panels)]
    figs += [p for p in [eval_curves(runs, images / "eval_curves.png")] if p is not None]
    for name in exp.instrument_figures:
        src = ROOT / exp.runs / name / "run" / "instruments.png"
        if src.exists():
            figs.append(Path(shutil.copy(src, images / f"{name}-instruments.png")))
        elif (images / f"{name}-instruments.png").exists():  # the copy of an earlier rendering
            figs.append(images / f"{name}-instruments.png")
    return figs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--render-only", action="store_true", help="render from the runs as they are")
    ap.add_argument("--experiment", choices=sorted(EXPERIMENTS), action="append",
                    help="which experiment (repeatable; default: all)")
    ap.add_argument("--concurrent", type=int, default=2,
                    help="cells at once (each about 3.5 GB of memory: six fill this 24 GiB machine)")
    ap.add_argument("--cells", default=None, metavar="GLOB", help="only the cells whose names match (rapolicy sweep's)")
    args = ap.parse_args()
    for name in args.experiment or EXPERIMENTS:
        exp = EXPERIMENTS[name]
        if not args.render_only:
            run_missing(exp, args.concurrent, args.cells)
        render(exp, load(exp))


if __name__ == "__main__":
    main()
