"""The ``rapolicy sweep`` / ``jobs/sweep.py`` command line and the SweepConfig it makes.

Apart from rapolicy_ray.experiment.sweep, and importing it only when a config is made, so ``--help`` imports
no torch.
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_EXPERIMENT = "rapolicy-sweep"


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    from ..core.numbers import count
    from .train_args import add_budget_arguments

    p.add_argument("--jobs", default=None, metavar="FILE", help="run a jobs file's cells instead (lines NAME TASK SEED "
                   "ARGS; experiment/jobs.py): finished cells skipped, a record per cell for the results pages")
    p.add_argument("--records", default=None, help="with --jobs: the records folder (default <run root>/records; the "
                   "committed ones: benchmarks/learning/records)")
    p.add_argument("--starts", default=None, help="with --jobs: SFT starts STARTS/<task>/policy for the cells that "
                   "start from one and name none")
    p.add_argument("--cells", default=None, metavar="GLOB", help="with --jobs: only the cells whose names match, e.g. "
                   "'wipe-od-*' (every line still checked)")
    p.add_argument("--tasks", default=None, help="comma-separated tasks, e.g. plug-charger,pick-banana")
    p.add_argument("--variants", default="rapolicy", help="comma-separated SPEC §5 variants (rapolicy_ray.config.variants)")
    p.add_argument("--seeds", default="0", help="comma-separated rollout seeds, e.g. 0,1,2")
    p.add_argument("--preset", default=None, help="train preset: debug, state, state-rel, state-rel-wide, vision or "
                   "default (default: default; with --jobs: each line's, else the train command's)")
    add_budget_arguments(p, " per cell")
    p.add_argument("--experiment", default=DEFAULT_EXPERIMENT, help="MLflow experiment holding every cell")
    p.add_argument("--sweep-id", default=None, help="tag of this sweep's cells (default: derived from --experiment)")
    p.add_argument("--run-root", default=None, help="cell runs, SFT starts, encoder (default runs/sweep-<experiment>)")
    p.add_argument("--mlflow-uri", default=None, help="tracking URI (default sqlite:///<run root>/mlflow.db)")
    p.add_argument("--sft-checkpoints", default=None, help="task=path,...: SFT starts to use instead of making them")
    p.add_argument("--encoder", default=None, help="pretrained encoder directory (default: the shipped one, docs/ENCODER.md; else <run root>/encoder)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a base-config field for every cell, e.g. --set offline_demos=true (repeatable)")
    p.add_argument("--concurrent", type=count, default=1, help="cells at once as Ray tasks (default 1: in turn)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")


def split(text: str) -> tuple[str, ...]:
    return tuple(p.strip() for p in text.split(",") if p.strip())


def parse_checkpoints(text: str | None) -> tuple[tuple[str, str], ...]:
    """``task=path,task=path`` -> ((task, path), ...)."""
    from ..envs import resolve_task

    out = []
    for item in split(text or ""):
        task, sep, path = item.partition("=")
        if not sep or not task or not path:
            raise ValueError(f"--sft-checkpoints wants task=path[,task=path...], got {item!r}")
        out.append((resolve_task(task.strip()), path.strip()))
    return tuple(out)


def base_config(args):
    """The preset with the command line's ``--set`` overrides, budget and worker counts: the same for every cell.

    Each cell's variant edits this base afterwards, so a variant's own fields win over ``--set``.
    """
    from ..config.train_config import Budget, train_preset

    cfg = train_preset(args.preset or "default")
    if getattr(args, "set", None):
        cfg = cfg.with_overrides(args.set)
    b = cfg.budget
    limits = {"online_minutes": args.budget_minutes, "robot_minutes": args.robot_minutes, "groups": args.groups}
    b = Budget(**{k: v if v is not None else getattr(b, k) for k, v in limits.items()})
    workers = {"learner_workers": args.learner_workers, "rollout_actors": args.rollout_actors}
    return cfg.replace(budget=b, **{k: v for k, v in workers.items() if v is not None})


def sweep_config_from_args(args, root: Path = Path("runs")):
    """The ``SweepConfig`` of a command line; ``root``: where the default run root ``sweep-<experiment>`` goes
    (jobs/sweep.py passes an absolute one)."""
    from .sweep import SweepConfig

    if not args.tasks:
        raise ValueError("a sweep needs --tasks (or --jobs FILE)")
    if args.cells:
        raise ValueError("--cells picks a jobs file's cells: give --jobs FILE, or drop --cells")
    seeds = []
    for s in split(args.seeds):
        try:
            seeds.append(int(s))
        except ValueError:
            raise ValueError(f"--seeds wants comma-separated integers, got {s!r}") from None
    return SweepConfig(tasks=split(args.tasks), variants=split(args.variants), seeds=tuple(seeds),
                       base=base_config(args), experiment=args.experiment,
                       run_root=Path(args.run_root or root / f"sweep-{args.experiment}"), mlflow_uri=args.mlflow_uri,
                       sweep_id=args.sweep_id, sft_checkpoints=parse_checkpoints(args.sft_checkpoints),
                       encoder_dir=args.encoder, concurrent=args.concurrent, progress=not args.quiet)


def jobs_run_from_args(args, root: Path = Path("runs")):
    """The ``JobsRun`` of ``sweep --jobs FILE``: the command line's budget, preset and ``--set``s are every cell's
    defaults (a line's own flags win)."""
    from .jobs import JobsRun

    if args.tasks or args.variants != "rapolicy" or args.seeds != "0":
        raise ValueError("--jobs names its cells itself: drop --tasks, --variants and --seeds")
    flags = {"--preset": args.preset, "--budget-minutes": args.budget_minutes, "--robot-minutes": args.robot_minutes,
             "--groups": args.groups, "--learner-workers": args.learner_workers, "--rollout-actors": args.rollout_actors}
    defaults = [x for k, v in flags.items() if v is not None for x in (k, str(v))]
    defaults += [x for s in args.set for x in ("--set", s)]
    jobs = Path(args.jobs)
    if not jobs.is_file():
        raise FileNotFoundError(f"--jobs {jobs}: no such jobs file")
    return JobsRun(jobs=jobs, run_root=Path(args.run_root or root / f"jobs-{jobs.stem}"),
                   records=Path(args.records) if args.records else None, concurrent=args.concurrent,
                   defaults=tuple(defaults), starts=Path(args.starts) if args.starts else None,
                   name=None if args.experiment == DEFAULT_EXPERIMENT else args.experiment, cells=args.cells)
