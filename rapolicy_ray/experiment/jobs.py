"""``rapolicy sweep --jobs FILE``: the cells of a jobs file, at most N at once, each its own ``rapolicy train``.

A jobs file is an experiment's registration and its cells::

    # What the experiment tests and its prediction, written before any cell ran (kept in the file, quoted by the
    # results page with held or failed).
    NAME TASK SEED ARGS...      ARGS go to `rapolicy train` after the runner's defaults (the last flag wins)

Every line is checked before anything runs (its task, its seed, its flags through the train command line), so a
typo fails at once, by line. Cell NAME runs in ``RUN_ROOT/NAME/run`` with its own MLflow sqlite store
(``RUN_ROOT/NAME/mlflow.db``: first writers of one sqlite file race on MLflow's schema migration) and its log in
``RUN_ROOT/NAME/log.txt``; a cell whose ``summary.json`` or whose record exists is finished and skipped (a fresh
checkout holds the committed records, not the runs: rerunning an experiment runs only what it lacks). Each finished cell's
record (records.py) is written to ``RECORDS/<experiment>/NAME.json`` (the experiment: the file's stem less
``_jobs``, or ``--experiment``), where the results pages read it. Cells
run as processes of their own (each with its own local Ray, or joining ``RAY_ADDRESS``), paced by the robot clock.
"""

from __future__ import annotations

import fnmatch
import os
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .records import write_record


@dataclass(frozen=True)
class Job:
    """One line of a jobs file."""

    name: str
    task: str
    seed: int
    args: tuple[str, ...]
    line: int


@dataclass(frozen=True)
class JobsRun:
    """Where and how a jobs file's cells run."""

    jobs: Path
    run_root: Path
    #: Where the records go: ``records/<jobs file stem>/<NAME>.json`` (default: RUN_ROOT/records).
    records: Path | None = None
    #: Cells at once (each a process; paced, so two on two cores keep their robot clocks).
    concurrent: int = 1
    #: Flags every cell gets before its own (its own win: argparse keeps the last).
    defaults: tuple[str, ...] = ()
    #: SFT starts: ``STARTS/<task>/policy`` for every cell whose variant starts from the SFT flow policy.
    starts: Path | None = None
    #: The experiment's name: its records' folder and its cells' MLflow experiment (None: the file's stem, less a
    #: ``_jobs`` suffix).
    name: str | None = None
    #: Only the cells whose names match this glob (``fnmatch``; None: every cell), e.g. one variant's seeds when the
    #: machine holds fewer cells at once than the file has; every line is still checked.
    cells: str | None = None

    @property
    def experiment(self) -> str:
        return self.name or self.jobs.stem.removesuffix("_jobs")


def read_jobs(path) -> tuple[str, list[Job]]:
    """(the registration: the comment lines, the cells) of a jobs file; a bad line is refused by number."""
    from ..envs import resolve_task

    header, jobs = [], []
    for n, raw in enumerate(Path(path).read_text().splitlines(), 1):
        line = raw.strip()
        if line.startswith("#"):
            header.append(line.lstrip("# "))
            continue
        if not line:
            continue
        parts = shlex.split(line)
        if len(parts) < 3 or not parts[2].isdigit():
            raise ValueError(f"{path} line {n}: expected NAME TASK SEED ARGS..., got {line!r}")
        try:
            resolve_task(parts[1])
        except ValueError as e:
            raise ValueError(f"{path} line {n} ({parts[0]}): {e}") from None
        jobs.append(Job(parts[0], parts[1], int(parts[2]), tuple(parts[3:]), n))
    names = [j.name for j in jobs]
    twice = sorted({x for x in names if names.count(x) > 1})
    if twice:
        raise ValueError(f"{path}: cell names repeat ({', '.join(twice)}); each NAME is one run directory")
    if not jobs:
        raise ValueError(f"{path} holds no cells (lines NAME TASK SEED ARGS...)")
    return "\n".join(header), jobs


def train_argv(run: JobsRun, job: Job) -> list[str]:
    """The ``rapolicy train`` command line of ``job`` (checked: its config is built, nothing runs); a cell stopped
    before its end (its run record there, no summary) goes on with ``--resume``, nothing recorded lost."""
    from ..core.numbers import OneLineParser
    from .train_args import add_train_arguments, train_config_from_args

    cell = run.run_root / job.name
    if (cell / "run" / "train_config.json").exists() and not (cell / "run" / "summary.json").exists():
        return ["train", "--resume", str(cell / "run"), "--quiet"]
    argv = ["train", "--task", job.task, "--seed", str(job.seed), *run.defaults, "--run-dir", str(cell / "run"),
            "--mlflow-uri", f"sqlite:///{(cell / 'mlflow.db').resolve()}", "--experiment", run.experiment,
            "--quiet", *job.args]
    parser = OneLineParser(prog="rapolicy train")
    add_train_arguments(parser)
    try:
        cfg = train_config_from_args(parser.parse_args(argv[1:])).check()
    except SystemExit:
        raise ValueError(f"{run.jobs} line {job.line} ({job.name}): its flags are not `rapolicy train`'s") from None
    except ValueError as e:
        raise ValueError(f"{run.jobs} line {job.line} ({job.name}): {e}") from None
    if run.starts is not None and cfg.starts_from_sft and "--sft-checkpoint" not in job.args:
        argv += ["--sft-checkpoint", str(run.starts / job.task / "policy")]
    return argv


def run_jobs(run: JobsRun, log=print) -> dict[str, list[str]]:
    """Run the cells not finished yet, at most ``concurrent`` at once; records for every finished cell.

    Returns the names ``finished`` (this call), ``skipped`` (finished before) and ``failed``."""
    _, jobs = read_jobs(run.jobs)
    commands = {j.name: train_argv(run, j) for j in jobs}  # every line checked before any runs
    if run.cells is not None:
        jobs = [j for j in jobs if fnmatch.fnmatchcase(j.name, run.cells)]
        if not jobs:
            raise ValueError(f"--cells {run.cells!r} matches no cell of {run.jobs}: its cells are "
                             f"{', '.join(commands)}")
    records = (run.records or run.run_root / "records") / run.experiment
    out: dict[str, list[str]] = {"finished": [], "skipped": [], "failed": []}
    recorded = {j.name for j in jobs if (records / f"{j.name}.json").exists()}
    todo = [j for j in jobs if not (run.run_root / j.name / "run" / "summary.json").exists() and j.name not in recorded]
    out["skipped"] = [j.name for j in jobs if j not in todo]
    for name in out["skipped"]:
        log(f"skip {name} (finished{'; its record is ' + str(records / name) + '.json' if name in recorded else ''})")
    live: dict[str, tuple[subprocess.Popen, float]] = {}
    while todo or live:
        while todo and len(live) < run.concurrent:
            job = todo.pop(0)
            live[job.name] = (_start(run.run_root / job.name, commands[job.name]), time.time())
            log(f"start {job.name}: rapolicy {shlex.join(commands[job.name])}")
        time.sleep(0.5)
        for name, (proc, t0) in list(live.items()):
            if proc.poll() is None:
                continue
            del live[name]
            finished = (run.run_root / name / "run" / "summary.json").exists()
            out["finished" if proc.returncode == 0 and finished else "failed"].append(name)
            log(f"{'done' if proc.returncode == 0 else 'failed'} {name} in {(time.time() - t0) / 60:.1f} wall min"
                f" (exit {proc.returncode}; {run.run_root / name / 'log.txt'})")
            if finished:  # recorded at once: a sweep cut off later keeps every cell it finished
                _record(run.run_root / name / "run", records / f"{name}.json", log)
    for job in jobs:  # runs finished before this sweep (or by hand) and not recorded by it: their records refreshed
        run_dir = run.run_root / job.name / "run"
        if job.name not in out["finished"] and (run_dir / "summary.json").exists():
            _record(run_dir, records / f"{job.name}.json", log)
    return out


def _record(run_dir: Path, path: Path, log) -> None:
    _, got = write_record(run_dir, path)
    log(f"record {path}: {got['final_success'][0]}/{got['final_success'][1]}")


def _start(cell: Path, argv: list[str]) -> subprocess.Popen:
    """``rapolicy ARGV`` as a process of its own, its output appended to ``cell/log.txt``."""
    cell.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    with open(cell / "log.txt", "a") as f:
        return subprocess.Popen([sys.executable, "-m", "rapolicy_ray.cli", *argv], stdout=f, stderr=subprocess.STDOUT,
                                env=env)
