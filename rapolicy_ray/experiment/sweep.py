"""Sweeps behind ``rapolicy sweep`` and ``jobs/sweep.py``: every (task, variant, seed) cell is its own MLflow run.

All cells of a sweep live in one experiment, tagged ``task``, ``variant``,
``seed`` and ``sweep_id``, and share one base config (preset, budget, workers,
operator): the variants differ only by their SPEC §5 edit. Every cell of a
task starts from the same SFT checkpoint, made once under the run root (or
given), so variants are compared from the same policy.

A failing cell becomes a FAILED run with an ``error`` tag and the sweep goes
on; a re-run skips the cells whose run is FINISHED. Locally cells run one after
another in this process; ``--concurrent N`` runs up to N cells at once as Ray
tasks (on a cluster; the cells then log from several processes, which sqlite
handles poorly: give such a sweep an MLflow server URI).
"""

from __future__ import annotations

import hashlib
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..config.train_config import TrainConfig
from ..config.variants import VARIANTS, apply_variant
from ..core.choices import pick
from ..envs import resolve_task
from .sweep_args import DEFAULT_EXPERIMENT


@dataclass(frozen=True)
class Cell:
    """One (task, variant, seed) of a sweep."""

    task: str
    variant: str
    seed: int

    @property
    def key(self) -> tuple[str, str, str]:
        """As the MLflow tags hold it (tags are strings)."""
        return self.task, self.variant, str(self.seed)

    @property
    def name(self) -> str:
        return f"{self.task}/{self.variant}/seed{self.seed}"


@dataclass(frozen=True)
class SweepConfig:
    """A sweep: the cells (tasks x variants x seeds), their shared base config, and where everything goes."""

    tasks: tuple[str, ...]
    variants: tuple[str, ...]
    seeds: tuple[int, ...]
    #: Preset, budget and worker counts shared by every cell (task, seed and variant are set per cell).
    base: TrainConfig = field(default_factory=TrainConfig)
    experiment: str = DEFAULT_EXPERIMENT
    #: Cell run directories, the per-task SFT starts, the encoder and (by default) mlflow.db go here.
    run_root: Path = Path("runs/sweep")
    mlflow_uri: str | None = None
    #: Tags every cell; None: derived from the experiment name (so a re-run finds its cells).
    sweep_id: str | None = None
    #: (task, checkpoint) pairs: SFT starts to use instead of making them.
    sft_checkpoints: tuple[tuple[str, str], ...] = ()
    encoder_dir: str | None = None
    #: Cells at once (Ray tasks); 1: one after another in this process.
    concurrent: int = 1
    progress: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "tasks", tuple(resolve_task(t) for t in self.tasks))
        for v in self.variants:
            pick(VARIANTS, v, "variant")
        for what in ("tasks", "variants", "seeds"):
            values = getattr(self, what)
            if not values:
                raise ValueError(f"a sweep needs at least one of {what}")
            if len(set(values)) != len(values):
                raise ValueError(f"{what} repeat: {', '.join(map(str, values))}")
        if self.concurrent < 1:
            raise ValueError(f"--concurrent must be >= 1, got {self.concurrent}")
        if self.sweep_id is not None and not re.fullmatch(r"[A-Za-z0-9._-]+", self.sweep_id):
            raise ValueError(f"sweep id {self.sweep_id!r}: use letters, digits, '.', '_' and '-' only")
        for task, path in self.sft_checkpoints:
            if resolve_task(task) not in self.tasks:
                raise ValueError(f"--sft-checkpoints names task {task!r}, which is not among --tasks")
            if not Path(path).exists():
                raise FileNotFoundError(f"SFT checkpoint of {task} not found: {path}")
        object.__setattr__(self, "run_root", Path(self.run_root).resolve())

    @property
    def id(self) -> str:
        return self.sweep_id or sweep_id_for(self.experiment)

    @property
    def uri(self) -> str:
        from .tracking import sqlite_uri

        return self.mlflow_uri or sqlite_uri(self.run_root)

    def cells(self) -> list[Cell]:
        """Task by task, seed by seed, every variant: a partial sweep already holds whole comparisons."""
        return [Cell(t, v, s) for t in self.tasks for s in self.seeds for v in self.variants]

    def cell_config(self, cell: Cell) -> TrainConfig:
        return apply_variant(self.base.replace(task=cell.task, seed=cell.seed), cell.variant)


def sweep_id_for(experiment: str) -> str:
    """A stable id of the experiment's sweep: the same name gives the same id on every machine and re-run."""
    return hashlib.sha1(experiment.encode()).hexdigest()[:12]


class SftStarts:
    """One SFT checkpoint per task, shared by every variant and seed of it: given, found under the run root, or made.

    A task whose SFT start cannot be made fails each of its cells with that error (made once, not retried per cell).
    """

    def __init__(self, cfg: SweepConfig, log=print):
        self.cfg, self.log = cfg, log
        self._got: dict[str, Path | Exception] = {}

    def get(self, task: str) -> Path | Exception:
        if task not in self._got:
            try:
                self._got[task] = self._make(task)
            except Exception as e:  # noqa: BLE001 - recorded on the task's cells, the sweep goes on
                self.log(f"sweep: SFT start of {task} failed: {e}")
                self._got[task] = e
        return self._got[task]

    def _make(self, task: str) -> Path:
        from ..workflows.workflow import run_sft

        given = {resolve_task(t): p for t, p in self.cfg.sft_checkpoints}.get(task)
        if given:
            return Path(given).resolve()
        d = self.cfg.run_root / "sft" / task
        if (d / "sft.json").exists() and (d / "policy" / "config.json").exists():  # sft.json is written last
            self.log(f"sweep: reusing the SFT start of {task} in {d}")
            return d / "policy"
        base = self.cfg.base
        self.log(f"sweep: making the SFT start of {task} in {d} (once: every variant and seed starts from it)")
        ckpt, result = run_sft(task, base.base_preset(), d, demos=base.sft_demos,
                               encoder_dir=self.cfg.encoder_dir, default_encoder_dir=self.cfg.run_root / "encoder",
                               trials=base.eval_trials, progress=self.cfg.progress, log=self.log)
        self.log(f"sweep: SFT start of {task}: {result.successes}/{result.trials}")
        return Path(ckpt).resolve()


def ensure_experiment(cfg: SweepConfig) -> None:
    """The sweep's experiment; with a sqlite store its artefacts go under the run root, beside mlflow.db.

    MLflow's default artefact root is ./mlruns of the working directory, which inside a Ray job is a
    temporary copy: a sweep's figures and summaries would vanish with it.
    """
    from mlflow.tracking import MlflowClient

    from .tracking import artifact_location

    client = MlflowClient(cfg.uri)
    if client.get_experiment_by_name(cfg.experiment) is None:
        client.create_experiment(cfg.experiment, artifact_location=artifact_location(cfg.uri))


def finished_cells(cfg: SweepConfig) -> dict[tuple[str, str, str], str]:
    """(task, variant, seed) -> run id of this sweep's FINISHED cell runs."""
    import mlflow

    mlflow.set_tracking_uri(cfg.uri)
    runs = mlflow.search_runs(experiment_names=[cfg.experiment],
                              filter_string=f"tags.sweep_id = '{cfg.id}' and attributes.status = 'FINISHED'")
    return {(r["tags.task"], r["tags.variant"], r["tags.seed"]): r["run_id"] for _, r in runs.iterrows()}


def open_cell_run(cfg: SweepConfig, cell: Cell) -> str:
    """The cell's MLflow run, created before anything can fail, so every failure has a run to be recorded on."""
    from .tracking import Tracker

    tags = {"task": cell.task, "variant": cell.variant, "seed": str(cell.seed), "sweep_id": cfg.id}
    return Tracker(cfg.uri, cfg.experiment, f"{cell.task}-{cell.variant}-seed{cell.seed}", tags=tags).run_id


def record_failure(cfg: SweepConfig, run_id: str, error: str, status: str = "FAILED") -> None:
    from .tracking import Tracker

    t = Tracker(cfg.uri, cfg.experiment, "", run_id=run_id)
    t.tag("error", error)
    t.finish(status)


def run_cell(cfg: SweepConfig, cell: Cell, run_id: str, checkpoint: Path | Exception, log=print) -> dict:
    """Train one cell into its run; a failure is recorded on the run and returned, not raised."""
    from .job import error_text, train

    t0 = time.time()
    try:
        if isinstance(checkpoint, Exception):
            raise checkpoint
        # The run id in the directory: a re-run of a failed cell gets a fresh one (replay refuses an old one).
        run_dir = cfg.run_root / cell.task / f"{cell.variant}-seed{cell.seed}-{run_id[:8]}"
        cell_cfg = cfg.cell_config(cell)
        if not cell_cfg.starts_from_sft:
            checkpoint = None  # hil-serl: its own policy from scratch, on the same demos, made in its run directory
        s = train(cell_cfg, run_dir, sft_checkpoint=checkpoint, encoder_dir=cfg.encoder_dir,
                  mlflow_uri=cfg.uri, experiment=cfg.experiment, run_id=run_id, tags={"sweep_id": cfg.id},
                  progress=cfg.progress, log=log)
        return {"status": "FINISHED", "final_success": s["final_success"], "seconds": time.time() - t0}
    except KeyboardInterrupt:
        record_failure(cfg, run_id, "KeyboardInterrupt", "KILLED")
        raise
    except Exception as e:  # noqa: BLE001 - any failure of a cell is the cell's, the sweep goes on
        # train() records its own failures; one before it (or inside its start) is recorded here. Idempotent.
        record_failure(cfg, run_id, error_text(e))
        return {"status": "FAILED", "error": error_text(e), "seconds": time.time() - t0}


def run_sweep(cfg: SweepConfig, log=print) -> dict:
    """Every cell not yet FINISHED; returns {"sweep_id", "experiment", "uri", "finished", "failed", "skipped"}."""
    cfg.run_root.mkdir(parents=True, exist_ok=True)
    ensure_experiment(cfg)
    cells = cfg.cells()
    done = finished_cells(cfg)
    todo = [c for c in cells if c.key not in done]
    log(f"sweep {cfg.id} ({cfg.experiment} at {cfg.uri}): {len(cells)} cells, {len(cells) - len(todo)} finished "
        f"before, {len(todo)} to run")
    for c in cells:
        if c.key in done:
            log(f"sweep: skip {c.name} (FINISHED run {done[c.key]})")
    sft = SftStarts(cfg, log)
    if cfg.concurrent > 1:
        results = _cells_on_ray(cfg, todo, sft, log)
    else:
        results = {}
        for i, c in enumerate(todo, 1):
            log(f"sweep: cell {i}/{len(todo)} {c.name}")
            checkpoint = sft.get(c.task)  # before the run opens: SFT is the task's, not the cell's
            results[c] = run_cell(cfg, c, open_cell_run(cfg, c), checkpoint, log)
            _log_result(c, results[c], log)
    out = {"sweep_id": cfg.id, "experiment": cfg.experiment, "uri": cfg.uri,
           "finished": [c.name for c, r in results.items() if r["status"] == "FINISHED"],
           "failed": {c.name: r["error"] for c, r in results.items() if r["status"] != "FINISHED"},
           "skipped": [c.name for c in cells if c.key in done]}
    log(f"sweep {cfg.id}: {len(out['finished'])} finished, {len(out['failed'])} failed, "
        f"{len(out['skipped'])} skipped (finished before)")
    return out


def _log_result(cell: Cell, r: dict, log) -> None:
    what = (f"final {r['final_success'][0]}/{r['final_success'][1]}" if r["status"] == "FINISHED"
            else f"error: {r['error']}")
    log(f"sweep: {cell.name} {r['status']} in {r['seconds']:.0f} s, {what}")


def _cells_on_ray(cfg: SweepConfig, cells: list[Cell], sft: SftStarts, log) -> dict[Cell, dict]:
    """Up to ``cfg.concurrent`` cells at once, each a Ray task; SFT starts are made here first, once per task."""
    from ..distributed.remote import run_queue
    from .job import error_text

    checkpoints = {t: sft.get(t) for t in dict.fromkeys(c.task for c in cells)}
    results, run_ids = {}, {}

    def submit(c: Cell, running: int, queued: int):
        run_ids[c] = run_id = open_cell_run(cfg, c)
        if isinstance(checkpoints[c.task], Exception):  # nothing to run remotely: record it here
            done(c, run_cell(cfg, c, run_id, checkpoints[c.task], log))
            return None
        # A concurrent-mode cell only orchestrates (its learner workers take the CPUs); the others compute.
        cpus = 0 if cfg.cell_config(c).mode == "concurrent" else 1
        log(f"sweep: started {c.name} ({running} running, {queued} queued)")
        return (cfg, c, run_id, checkpoints[c.task]), {"num_cpus": cpus, "name": f"cell {c.name}"}

    def done(c: Cell, result) -> None:
        if isinstance(result, Exception):
            record_failure(cfg, run_ids[c], error_text(result))
            result = {"status": "FAILED", "error": error_text(result), "seconds": 0.0}
        results[c] = result
        _log_result(c, result, log)

    run_queue(run_cell, cells, cfg.concurrent, submit, done)
    return results
