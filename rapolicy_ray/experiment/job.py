"""The training job behind ``rapolicy train`` and ``jobs/train.py``: SFT start, an online phase, evaluation.

The online phase depends on ``TrainConfig.mode`` (the SPEC §5 variant):
"concurrent" is RAPolicy on Ray (launch.OnlineRun), "sequential" the
collect-then-train rounds of rapolicy_ray.distributed.sequential, "none" (variant sft) no
online phase at all. Every mode ends in the same place (``_finish``): the
final evaluation, the SPEC §6 metrics, the artefacts and the summary, so the
MLflow runs of all variants read alike.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..analysis.plots import rollout_curves
from ..config.builder import Builder, Factories
from ..config.train_config import TrainConfig
from ..core.clock import robot_utilisation
from ..core.paths import check_directory, make_directory
from ..core.stages import Stages
from ..core.stats import wilson
from ..core.storage import RunRoot, fetch_tree, is_uri
from ..distributed.cluster import check_resources, init_ray
from ..distributed.launch import OnlineRun, write_json
from ..envs import PROPRIO_DIM, resolve_task
from ..policy.policy import Policy
from ..replay.schema import Dims
from ..workflows.evaluate import EvalResult, evaluate
from ..workflows.workflow import SFT_STAGES
from .resume import RunRecord, check_not_older, resume_job, write_run_record
from .start import check_start_actor, sft_start
from .tracking import Tracker, default_uri

#: Titles of the rollout-curve figure per mode.
MODE_TITLES = {"concurrent": "online", "sequential": "sequential rounds"}


@dataclass
class Start:
    """What every mode starts from: the task, run directory, the SFT policy and its evaluation, the MLflow run."""

    cfg: TrainConfig
    task: str
    run: Path
    checkpoint: Path
    policy: Policy
    sft_eval: EvalResult
    tracker: Tracker
    progress: bool = True
    log: Callable = print
    #: Go on with the run recorded in ``run`` (replay recovered, learner restored).
    resume: bool = False
    #: The job's stages so far, timed (the job ends with their table).
    stages: Stages = field(default_factory=Stages)
    #: Where the run lives: ``run`` itself, or an object store that ``run`` is the local copy of.
    root: RunRoot | None = None


@dataclass
class Outcome:
    """What an online phase leaves for the final evaluation and the summary."""

    #: The policy to evaluate (the SFT policy object, its actor updated in place).
    policy: Policy
    #: Episodes: online_s, robot_total_s, autonomous, intervened, policy_versions.
    history: list[dict] = field(default_factory=list)
    totals: dict = field(default_factory=dict)
    version: int = 0
    #: Already known final evaluation (mode "none": the SFT evaluation is the final one).
    final_eval: EvalResult | None = None
    #: The final policy's directory when nothing new is saved.
    final_dir: Path | None = None


def train(cfg: TrainConfig, run_dir, *, sft_checkpoint=None, encoder_dir=None, mlflow_uri: str | None = None,
          experiment: str = "rapolicy", run_name: str | None = None, run_id: str | None = None,
          tags: dict | None = None, resume: bool = False, progress: bool = True, log=print) -> dict:
    """Run the whole job; returns the summary also written to ``run_dir/summary.json``.

    ``run_dir``: a local path or a URI (``s3://bucket/prefix``; rapolicy_ray.core.storage): the store is checked
    before any work, the run worked in a local copy and written through to it.

    ``run_id``: log into this existing MLflow run (a sweep creates its cells' runs); ``tags`` are added to it.
    ``resume``: go on with the stopped run in ``run_dir`` (its recorded config, SFT start, MLflow run, replay
    and last learner checkpoint); ``cfg`` may extend the budget, any other change is refused (rapolicy_ray.experiment.resume).
    """
    cfg.check()
    root = open_root(run_dir, resume, log)
    run = root.local
    if sft_checkpoint is not None and is_uri(sft_checkpoint) and not resume:
        # A start on a store: copied into the run, which then holds it (and every node fetches it from there).
        log(f"SFT start {sft_checkpoint}: copied to {fetch_tree(str(sft_checkpoint), run / 'sft-start')}")
        sft_checkpoint = run / "sft-start"
    record = None
    if resume:
        cfg, record = resume_job(run, cfg, mlflow_uri, sft_checkpoint)
        sft_checkpoint, mlflow_uri, experiment, run_id = (record.sft_checkpoint, record.mlflow_uri, record.experiment,
                                                          record.mlflow_run_id)
    task = resolve_task(cfg.task)
    build = Builder(cfg)
    check_before_work(cfg, task, build, sft_checkpoint, root, log)
    make_directory(run, "--run-dir")
    # SFT made here (encoder, demos, SFT, its evaluation) or given (its evaluation), then online and final.
    stages = Stages(log, total=(0 if record else SFT_STAGES if sft_checkpoint is None else 1) + 2)
    if record is not None:  # resumed: the recorded SFT start, not evaluated again
        checkpoint, policy, sft_eval = Path(sft_checkpoint), build.policy(sft_checkpoint, task=task), record.sft_eval
    else:
        checkpoint, policy, sft_eval = sft_start(cfg, task, run, sft_checkpoint, encoder_dir, progress, log, stages)
    # On a store's root the sqlite file is the run's own (written through with it) and the artefacts on the store.
    tracker = Tracker(mlflow_uri or default_uri(run if root.remote else run.parent), experiment,
                      run_name or f"{task}-{cfg.variant}-{int(time.time())}", run_id=run_id,
                      artifacts=f"{root.uri}/mlflow-artifacts" if root.remote else None)
    start = Start(cfg, task, run, checkpoint, policy, sft_eval, tracker, progress, log, resume=resume, stages=stages,
                  root=root)
    try:
        if record is None:
            _record_start(start, tags)
            write_run_record(run, RunRecord(cfg, str(checkpoint), sft_eval, tracker.uri, experiment, tracker.run_id))
            root.sync()
        else:
            tracker.reopen()  # params and tags are the run's already (MLflow refuses a changed param)
        with stages.stage(f"online learning ({cfg.variant}, {cfg.mode}; {cfg.budget.text()})"):
            outcome = MODES[cfg.mode](start)
        return _finish(start, outcome)
    except BaseException as e:
        # The run says why it failed (a sweep lists it; `mlflow ui` shows it), then the error goes on up.
        tracker.tag("error", error_text(e))
        tracker.finish("KILLED" if isinstance(e, KeyboardInterrupt) else "FAILED")
        raise


def check_before_work(cfg: TrainConfig, task: str, build: Builder, sft_checkpoint, root: RunRoot,
                      log=print) -> None:
    """What can refuse the run, checked before a file is written or a demo recorded: the cluster's address, a
    user's robot factory, the SFT start, a replay placed away from a local run root, and whether the cluster can
    place the learner workers and robots."""
    if cfg.replay_placement is not None and not root.remote:
        raise ValueError(f"--replay-resources places the replay on another node, but the run root {root.uri} is this "
                         "machine's disk, which that node may not see; give an object store's root "
                         "(--run-dir s3://bucket/run) or leave the replay on the driver's node")
    if cfg.mode == "concurrent":
        from ..distributed.ray_address import probe_environment

        probe_environment()  # a dead RAY_ADDRESS fails now, not after the SFT start's evaluation
    if cfg.factories.env != Factories().env:
        # A user's robot factory is called once now: one that returns the wrong kind of object fails here, by
        # name, not after the demos and SFT (Builder.env checks what it returns).
        probe = build.env(task)
        getattr(probe, "close", lambda: None)()
    if sft_checkpoint is not None:
        # A bad checkpoint, or one of another kind of actor than the run trains, fails before anything is written.
        check_start_actor(cfg, build.policy(sft_checkpoint, task=task), Path(sft_checkpoint))
    if cfg.mode == "concurrent":  # more workers than the cluster has CPUs would wait at "groups 0" for ever
        init_ray()
        check_resources(cfg, log)


def open_root(run_dir, resume: bool, log=print) -> RunRoot:
    """The run's root, checked before any work: a store that cannot be used, or a new run onto a recorded
    one, fails here with nothing written. Resumed from a store: its run copied here first (a fresh node)."""
    root = RunRoot.of(run_dir)
    root.check()
    check_directory(root.local, "--run-dir")  # a file, or under one, or not writable: refused before any work
    if resume:
        if root.remote:
            log(f"resuming from {root.uri}: {root.pull()} files copied to {root.local}")
        return root
    if root.has_files("replay", ".arrow") or (root.remote and any((root.local / "replay").glob("*.arrow"))):
        raise FileExistsError(f"{root.uri} already holds a run's replay: go on with it (--resume {root.uri}) or "
                              "pick a new --run-dir; nothing was changed")
    if root.remote and root.local.exists():  # a start that failed before its first shard: nothing to keep
        log(f"{root.local}: the local copy of an unfinished start of {root.uri} is replaced")
        shutil.rmtree(root.local)
    return root


def error_text(e: BaseException, limit: int = 4000) -> str:
    """``Type: message``, cut to fit an MLflow tag."""
    return f"{type(e).__name__}: {e}"[:limit]


def _record_start(s: Start, tags: dict | None) -> None:
    """Tags, params and the SFT evaluation: the same on every variant's run."""
    cfg = s.cfg
    for k, v in {"task": s.task, "variant": cfg.variant, "seed": cfg.seed, "mode": cfg.mode, **(tags or {})}.items():
        s.tracker.tag(k, v)
    s.tracker.params(cfg.flat())
    s.tracker.params({"sft_checkpoint": str(s.checkpoint), "run_dir": str(s.run)})
    _log_eval(s.tracker, "eval/sft_", s.sft_eval, 0)
    s.tracker.flush()


def _log_eval(tracker: Tracker, prefix: str, result: EvalResult, step: int) -> None:
    """``<prefix>success_rate``, ``<prefix>successes`` and ``<prefix>trials`` (the n/N of a results table)."""
    tracker.metric(f"{prefix}success_rate", result.success_rate, step)
    tracker.metric(f"{prefix}successes", result.successes, step)
    tracker.metric(f"{prefix}trials", result.trials, step)


def _run_concurrent(s: Start) -> Outcome:
    """RAPolicy: rollout and learning at once on Ray (launch.OnlineRun logs its metrics live)."""
    init_ray()
    p = s.policy
    online = OnlineRun(s.cfg, s.run, s.checkpoint, tracker=s.tracker, resume=s.resume, log=s.log, root=s.root)
    initial = offline_start(s)
    try:
        online.start(Dims(p.feature_dim, PROPRIO_DIM, p.chunk_len, p.action_dim), initial)
        totals = online.run()
        version, state = online.final_weights()
    finally:
        online.shutdown()
    if state is not None:
        p.load_actor_state_dict(state)
    return Outcome(p, online.history, totals, version)


def offline_start(s: Start) -> list:
    """The replay's offline initialisation when the config asks for it (SPEC §2), else nothing."""
    if not s.cfg.offline_demos or s.resume:
        return []
    from ..workflows.offline import initial_episodes

    return initial_episodes(s.checkpoint, s.policy, s.cfg.rollout.gamma_step, s.cfg.seed, s.cfg.offline_chunk_stride)


def _run_sequential(s: Start) -> Outcome:
    """Collect-then-train rounds in this process, same budget; its metrics logged as each round ends, by the
    concurrent run's logger (core.metrics.RunLog)."""
    from ..core.metrics import RunLog
    from ..distributed.sequential import run_sequential

    out = run_sequential(s.cfg, s.checkpoint, s.run, log=s.log, initial=offline_start(s), run_log=RunLog(s.tracker))
    totals = {k: out[k] for k in ("episodes", "groups", "robot_s", "online_s", "sim_wall_s", "periodic_eval")}
    versions = [v for h in out["history"] for v in h["policy_versions"]]
    return Outcome(out["policy"], out["history"], {**totals, "version": max(versions, default=0)},
                   max(versions, default=0))


def _run_none(s: Start) -> Outcome:
    """Variant sft: no online phase; the SFT start is the final policy and its evaluation the final one."""
    totals = {"episodes": 0, "groups": 0, "robot_s": 0.0, "online_s": 0.0, "version": 0}
    return Outcome(s.policy, [], totals, 0, final_eval=s.sft_eval, final_dir=s.checkpoint)


MODES = {"concurrent": _run_concurrent, "sequential": _run_sequential, "none": _run_none}


def _finish(s: Start, o: Outcome) -> dict:
    """Final evaluation (exploration noise off), metrics, figure, eval.md, summary.json, artefacts; run FINISHED."""
    cfg, run, t = s.cfg, s.run, s.tracker
    check_not_older(run / "summary.json", o.version, o.totals.get("groups", 0))
    final_dir = o.final_dir or o.policy.save(run / "final_policy")
    with s.stages.stage(f"final evaluation ({cfg.eval_trials} trials per prompt, no exploration noise)"):
        result = o.final_eval or evaluate(o.policy, s.task, cfg.eval_trials, steps=cfg.rollout.flow_steps,
                                          progress=s.progress, make_env=Builder(cfg).env)
    # After the periodic evaluations' steps (online seconds), so the latest eval/ value is the final one.
    _log_eval(t, "eval/", result, int(o.totals.get("online_s", 0)) + 1)
    utilisation = robot_utilisation(o.totals.get("robot_s", 0.0), o.totals.get("sim_wall_s"))
    if utilisation is not None:  # the robot clock's wall, and the robot's share of it (issue 16)
        t.metric("time/sim_wall_s", o.totals["sim_wall_s"], 0)
        t.metric("time/robot_utilisation", utilisation, 0)
    artefacts = [run / "eval.md", run / "summary.json"]
    if o.history:
        title = f"{s.task}: {cfg.variant} ({MODE_TITLES.get(cfg.mode, cfg.mode)})"
        artefacts.insert(0, rollout_curves(o.history, run / "rollout_curves.png", title))
    (run / "eval.md").write_text(f"SFT start\n\n{s.sft_eval.table()}\n\nAfter {cfg.variant}\n\n{result.table()}\n")
    summary = {"task": s.task, "variant": cfg.variant, "mode": cfg.mode, "seed": cfg.seed, "run_dir": str(run),
               "run_root": s.root.uri if s.root is not None else str(run),
               "mlflow_run_id": t.run_id, "mlflow_uri": t.uri,
               "sft_success": [s.sft_eval.successes, s.sft_eval.trials],
               "final_success": [result.successes, result.trials], "final_policy": str(final_dir),
               "sft_success_ci95": list(wilson(s.sft_eval.successes, s.sft_eval.trials)),
               "final_success_ci95": list(wilson(result.successes, result.trials)),
               # (prompt, successes, trials): the five-task table is per prompt (the paper's Table II).
               "sft_per_prompt": [list(r) for r in s.sft_eval.rows], "final_per_prompt": [list(r) for r in result.rows],
               "final_version": o.version, **o.totals,
               "robot_utilisation": utilisation,
               "policy_versions_used": sorted({v for h in o.history for v in h["policy_versions"]}),
               "stage_seconds": [[name, seconds] for name, seconds in s.stages.times],
               "episodes_history": o.history}
    write_json(run / "summary.json", summary)
    if cfg.mode == "concurrent":
        from ..analysis.diagnose import instrument_figure

        t.flush()
        artefacts.append(instrument_figure(run))
    for path in artefacts:
        t.artifact(path)
    t.finish()
    if s.root is not None and s.root.remote:  # the concurrent run's replay is on the store already (sealed)
        s.root.sync(skip=("replay", "ray_results") if cfg.mode == "concurrent" else ("ray_results",))
    s.log(f"\n{run / 'eval.md'}:\n" + (run / "eval.md").read_text())
    s.log(f"stage times:\n{s.stages.table()}")
    return summary
