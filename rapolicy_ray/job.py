"""The training job behind ``rapolicy train`` and ``jobs/train.py``: SFT start, online RAPolicy, evaluation."""

from __future__ import annotations

import time
from pathlib import Path

from .envs import PROPRIO_DIM, make_env, resolve_task
from .launch import OnlineRun, init_ray, write_json
from .plots import rollout_curves
from .policy.config import preset as policy_preset
from .policy.evaluate import evaluate
from .policy.policy import Policy
from .policy.workflow import run_sft
from .replay.schema import Dims
from .tracking import Tracker, sqlite_uri
from .train_config import TrainConfig


def train(cfg: TrainConfig, run_dir, *, sft_checkpoint=None, encoder_dir=None, mlflow_uri: str | None = None,
          experiment: str = "rapolicy", run_name: str | None = None, progress: bool = True, log=print) -> dict:
    """Run the whole job; returns the summary also written to ``run_dir/summary.json``."""
    if cfg.mode != "concurrent":
        raise ValueError(f"train() runs the concurrent mode only, not mode {cfg.mode!r} (variant {cfg.variant!r}): "
                         "sequential rounds are rapolicy_ray.sequential.run_sequential, the SFT start is run_sft")
    task = resolve_task(cfg.task)
    run = Path(run_dir).resolve()
    run.mkdir(parents=True, exist_ok=True)
    pol_preset = policy_preset(cfg.policy_preset)
    env = make_env(task, render=False)
    sft_eval = None
    if sft_checkpoint is None:
        log(f"no SFT checkpoint given: recording demos and fine-tuning ({cfg.policy_preset} policy)")
        sft_checkpoint, sft_eval = run_sft(task, pol_preset, run / "sft", demos=cfg.sft_demos,
                                           encoder_dir=encoder_dir or run.parent / "encoder",
                                           trials=cfg.eval_trials, progress=progress, log=log)
    sft_checkpoint = Path(sft_checkpoint).resolve()  # train workers run in another working directory
    sft_policy = Policy.load(sft_checkpoint, task=task)
    if sft_eval is None:
        if sft_policy.chunk_len != env.task.chunk_len:
            raise ValueError(f"SFT checkpoint makes chunks of {sft_policy.chunk_len}, task {task!r} uses "
                             f"H = {env.task.chunk_len}")
        sft_eval = evaluate(sft_policy, task, cfg.eval_trials, progress=progress)
    log(f"SFT start: {sft_eval.successes}/{sft_eval.trials} successes")
    tracker = Tracker(mlflow_uri or sqlite_uri(run.parent), experiment, run_name or f"{task}-{int(time.time())}",
                      tags={"task": task, "variant": cfg.variant, "seed": str(cfg.seed)})
    tracker.params(cfg.flat())
    tracker.params({"sft_checkpoint": str(sft_checkpoint), "run_dir": str(run)})
    tracker.metric("eval/sft_success_rate", sft_eval.success_rate, 0)
    init_ray()
    dims = Dims(sft_policy.feature_dim, PROPRIO_DIM, sft_policy.chunk_len, sft_policy.action_dim)
    online = OnlineRun(cfg, run, sft_checkpoint, tracker=tracker, log=log)
    status = "FAILED"
    try:
        online.start(dims)
        totals = online.run()
        version, state = online.final_weights()
        if state is not None:
            sft_policy.load_actor_state_dict(state)
        final_dir = sft_policy.save(run / "final_policy")
        result = evaluate(sft_policy, task, cfg.eval_trials, steps=cfg.rollout.flow_steps, progress=progress)
        status = "FINISHED"
    finally:
        online.shutdown()
        if status != "FINISHED":
            tracker.finish("FAILED")
    tracker.metric("eval/success_rate", result.success_rate, 1)
    curves = rollout_curves(online.history, run / "rollout_curves.png", f"{task}: RAPolicy online")
    (run / "eval.md").write_text(f"SFT start\n\n{sft_eval.table()}\n\nAfter online RAPolicy\n\n{result.table()}\n")
    summary = {"task": task, "run_dir": str(run), "mlflow_run_id": tracker.run_id, "mlflow_uri": tracker.uri,
               "sft_success": [sft_eval.successes, sft_eval.trials], "final_success": [result.successes, result.trials],
               "final_policy": str(final_dir), "final_version": version, **totals,
               "policy_versions_used": sorted({v for h in online.history for v in h["policy_versions"]}),
               "episodes_history": online.history}
    write_json(run / "summary.json", summary)
    for path in (curves, run / "eval.md", run / "summary.json"):
        tracker.artifact(path)
    tracker.finish()
    log(f"\n{run / 'eval.md'}:\n" + (run / "eval.md").read_text())
    return summary
