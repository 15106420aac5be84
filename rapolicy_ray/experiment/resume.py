"""Resuming a stopped run: what a run directory records when it starts, and how a later job reads it back.

A run directory holds everything a later job needs to go on where the last
one stopped: the durable replay (``replay/``, ReplayBuffer.recover), the
learner's checkpoints (``ray_results/learner``, restored by Ray Train because
the run name and storage path are the same), the clocks (``online_progress.json``)
and, written here at the start, the configuration (``train_config.json``) and
the SFT start and MLflow run (``run.json``). A resumed job may run longer or
elsewhere (``MUTABLE``), not learn differently: any other field its flags set
differently is refused, by name.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..config.train_config import Budget, TrainConfig
from ..core.paths import read_json_file
from ..core.storage import RunRoot
from ..distributed.run_files import read_progress
from ..workflows.evaluate import EvalResult

CONFIG_FILE = "train_config.json"
RUN_FILE = "run.json"
#: Written into run.json; a run directory of another format version is refused, not half-read.
RUN_FORMAT, RUN_FORMAT_VERSION = "rapolicy-run", 1
SQLITE = "sqlite:///"
#: TrainConfig fields a resumed job may change: how long and where it runs, not what it learns.
MUTABLE = ("budget", "use_gpu", "rollout_placement", "learner_placement", "rollout_max_restarts",
           "learner_max_failures", "log_every_s")


@dataclass(frozen=True)
class RunRecord:
    """What a run directory records at its start for a later job to resume it."""

    #: The configuration the run started with.
    config: TrainConfig
    #: The SFT start checkpoint (absolute path).
    sft_checkpoint: str
    #: The SFT start's evaluation (not repeated on resume).
    sft_eval: EvalResult
    #: The MLflow tracking URI the run logs to.
    mlflow_uri: str
    #: The MLflow experiment name.
    experiment: str
    #: The MLflow run every job of this run logs into.
    mlflow_run_id: str


def write_run_record(run_dir, record: RunRecord) -> None:
    """``train_config.json`` and ``run.json`` in ``run_dir`` (each replaced atomically).

    The SFT start and an sqlite tracking file inside the run are written relative to it, so the run resumes
    wherever its directory is copied (a run root on an object store resumed on a fresh node)."""
    run = Path(run_dir)
    info = {k: v for k, v in dataclasses.asdict(record).items() if k not in ("config", "sft_eval")}
    info["sft_checkpoint"] = _inside(run, record.sft_checkpoint) or record.sft_checkpoint
    inside = record.mlflow_uri.startswith(SQLITE) and _inside(run, record.mlflow_uri[len(SQLITE):])
    if inside:
        info["mlflow_uri"] = SQLITE + inside  # three slashes and a relative path: the run directory's file
    info["sft_eval"] = dataclasses.asdict(record.sft_eval)
    info.update(format=RUN_FORMAT, format_version=RUN_FORMAT_VERSION)
    for name, data in ((CONFIG_FILE, dataclasses.asdict(record.config)), (RUN_FILE, info)):
        tmp = run / (name + ".tmp")
        tmp.write_text(json.dumps(data, indent=2, allow_nan=False))  # a NaN is not JSON: a resume could not read it
        tmp.replace(run / name)


def read_run_record(run_dir) -> RunRecord:
    """The record of the run in ``run_dir``; a clear error when there is none to resume."""
    run = Path(run_dir)
    missing = [n for n in (CONFIG_FILE, RUN_FILE) if not (run / n).is_file()]
    if missing:
        raise FileNotFoundError(f"cannot resume {run}: no {' or '.join(missing)} there (not a run directory, "
                                "or a run started before runs recorded their configuration)")
    try:
        fix = "the run record is damaged: restore it from a copy of the run, or start a new run directory"
        info = read_json_file(run / RUN_FILE, fix)
        found = (info.get("format"), info.get("format_version"))
        if found != (RUN_FORMAT, RUN_FORMAT_VERSION):
            raise ValueError(f"cannot resume {run}: it was written as {found[0]!r} version {found[1]}, this rapolicy "
                             f"resumes {RUN_FORMAT!r} version {RUN_FORMAT_VERSION}; start a new run directory "
                             "(its replay shards can still be read with ReplayBuffer.recover)")
        cfg = TrainConfig.from_dict(read_json_file(run / CONFIG_FILE, fix))
        ev = info["sft_eval"]
        sft_eval = EvalResult(ev["task"], [tuple(r) for r in ev["rows"]], list(ev["episode_lengths"]))
        uri = info["mlflow_uri"]
        if uri.startswith(SQLITE) and not uri[len(SQLITE):].startswith("/"):
            uri = SQLITE + str((run / uri[len(SQLITE):]).resolve())
        return RunRecord(cfg, str((run / info["sft_checkpoint"]).resolve()), sft_eval, uri, info["experiment"],
                         info["mlflow_run_id"])
    except (json.JSONDecodeError, KeyError, TypeError) as e:
        raise ValueError(f"cannot resume {run}: its {CONFIG_FILE} / {RUN_FILE} are unreadable ({e!r})") from None


def _inside(run: Path, path: str) -> str | None:
    """``path`` relative to the run directory, or None when it lies outside it."""
    try:
        return Path(path).resolve().relative_to(run.resolve()).as_posix()
    except ValueError:
        return None


def check_resume(saved: TrainConfig, given: TrainConfig) -> TrainConfig:
    """The resumed job's config: ``saved`` with ``given``'s MUTABLE fields; any other difference is refused."""
    from ..envs import resolve_task

    if resolve_task(saved.task) != resolve_task(given.task):
        raise ValueError(f"cannot resume: the run trains on task {saved.task!r}, the flags say {given.task!r}")
    a, b = saved.replace(task=given.task).flat(), given.flat()
    fixed = [k for k in sorted(set(a) | set(b)) if k.split(".")[0] not in MUTABLE and a.get(k) != b.get(k)]
    if fixed:
        diffs = "; ".join(f"{k}: run {a.get(k)}, flags {b.get(k)}" for k in fixed[:8])
        more = f" (and {len(fixed) - 8} more)" if len(fixed) > 8 else ""
        raise ValueError(f"cannot resume with a different configuration: {diffs}{more}. A resumed job may change "
                         f"only {', '.join(MUTABLE)}; drop the other flags to use the run's own")
    return dataclasses.replace(saved, **{k: getattr(given, k) for k in MUTABLE})


def check_budget_left(run_dir, budget: Budget) -> None:
    """Refuse a resume whose budget the run has already spent (a finished run resumed as it was, or with a lower
    limit): it would train nothing, and its end would be written over the run's newer policy and summary."""
    done = read_progress(run_dir)
    if not done:
        return
    spent = [(what, flag, have, limit) for what, flag, have, limit in (
        ("update groups", "--groups", done["groups"], budget.groups),
        ("robot minutes", "--robot-minutes", done["robot_s"] / 60, budget.robot_minutes),
        ("online minutes", "--budget-minutes", done["online_s"] / 60, budget.online_minutes))
        if limit is not None and have >= limit]
    if spent:
        what = "; ".join(f"{have:g} {name} done, the budget is {limit:g}" for name, _, have, limit in spent)
        fix = " and ".join(f"{flag} N (N > {have:g})" for _, flag, have, _ in spent)
        raise ValueError(f"cannot resume {run_dir}: its budget is already spent ({what}); extend it with {fix}. "
                         "Nothing was changed")


def check_not_older(summary_path: Path, version: int, groups: int) -> None:
    """Never write an older policy over a newer one, nor a summary of fewer groups than the run has done: a
    resumed job ends on at least the policy version and group count of the run's earlier end."""
    if not summary_path.is_file():
        return
    before = json.loads(summary_path.read_text())
    older = [f"{k} {now} < {before[k]}" for k, now in (("final_version", version), ("groups", groups))
             if k in before and now < before[k]]
    if older:
        raise RuntimeError(f"{summary_path.parent}: this job ended on an older policy than the run's last end "
                           f"({', '.join(older)}); final_policy and summary.json are kept as they were")


def resume_job(run_dir, cfg: TrainConfig, mlflow_uri: str | None = None,
               sft_checkpoint=None) -> tuple[TrainConfig, RunRecord]:
    """(the config to run, the record) for ``job.train(..., resume=True)``; refuses what contradicts the run.

    The MLflow experiment and run and the SFT start are the recorded ones; a
    tracking URI or SFT checkpoint, when given, must be the run's (the run id
    means nothing in another store; the learner's checkpoint belongs to its start).
    """
    record = read_run_record(run_dir)
    cfg = check_resume(record.config, cfg)
    if cfg.mode != "concurrent":
        raise ValueError(f"only the concurrent mode resumes; this run's mode is {cfg.mode!r}")
    check_budget_left(run_dir, cfg.budget)
    if sft_checkpoint is not None and Path(sft_checkpoint).resolve() != Path(record.sft_checkpoint).resolve():
        raise ValueError(f"cannot resume: the run started from {record.sft_checkpoint}, not {sft_checkpoint}")
    if mlflow_uri is not None and mlflow_uri != record.mlflow_uri:
        raise ValueError(f"cannot resume: the run logs to MLflow at {record.mlflow_uri}, not {mlflow_uri}")
    return cfg, record


def config_for_resume(args: argparse.Namespace, from_args: Callable[..., TrainConfig]) -> TrainConfig:
    """The config a ``train --resume RUN_DIR`` command line asks for: the run's own, changed by the flags given.

    ``from_args(args, base=...)`` is the CLI's flags-to-config function. The
    flags apply to the run's saved config (task and variant default to the
    run's), except that a ``--preset`` other than the default rebuilds from
    that preset, so the original command line plus ``--resume`` gives back the
    saved config; check_resume refuses what the flags change beyond MUTABLE.
    """
    if args.run_dir is not None and RunRoot.of(args.run_dir).uri != RunRoot.of(args.resume).uri:
        raise ValueError(f"--run-dir {args.run_dir} and --resume {args.resume} name different runs; give --resume only")
    root = RunRoot.of(args.resume)
    if root.remote:  # a run on an object store: its record read from the local copy, made now
        root.check()
        root.pull()
    saved = read_run_record(root.local).config
    values = dict(vars(args))
    if values.get("task") is None:
        values["task"] = saved.task
    if values.get("variant") in (None, "rapolicy"):
        values["variant"] = saved.variant
    ns = argparse.Namespace(**values)
    given = from_args(ns) if values.get("preset") not in (None, "default") else from_args(ns, base=saved)
    return check_resume(saved, given)
