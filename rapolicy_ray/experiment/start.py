"""The policy an online run starts from: the given SFT checkpoint, or demos and SFT made here; a baseline with a
policy of its own gets it here (HIL-SERL's Gaussian from scratch; EXPO-FT's edit and selector around the SFT
flow policy), and a start of the wrong kind is refused with the fix."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..config.builder import Builder
from ..config.train_config import TrainConfig
from ..core.stages import Stages
from ..objectives import actor_mismatch
from ..policy.config import PolicyConfig
from ..policy.policy import Policy
from ..workflows.evaluate import evaluate
from ..workflows.workflow import run_sft


def sft_start(cfg: TrainConfig, task: str, run: Path, checkpoint, encoder_dir, progress: bool, log,
              stages: Stages | None = None):
    """(checkpoint, policy, evaluation) of the SFT start: the given checkpoint, or demos + SFT made here."""
    stages = stages or Stages(log)
    sft_eval = None
    build = Builder(cfg)
    if checkpoint is None:
        log(f"no SFT checkpoint given: recording demos and fine-tuning ({cfg.policy_preset} policy)")
        checkpoint, sft_eval = run_sft(task, cfg.start_preset(), run / "sft", demos=cfg.sft_demos,
                                       encoder_dir=encoder_dir, default_encoder_dir=run.parent / "encoder",
                                       trials=cfg.eval_trials, progress=progress, log=log, stages=stages,
                                       make_env=build.env)
    checkpoint = Path(checkpoint).resolve()  # train workers run in another working directory
    policy = build.policy(checkpoint, task=task)
    check_start_actor(cfg, policy, checkpoint)  # before any rollout
    if cfg.rollout.flow_steps not in (None, policy.actor.config.flow_steps):
        sft_eval = None  # flow-steps-2/3: the start is measured with the Euler steps the variant acts with
    if sft_eval is None:  # evaluate() refuses a checkpoint whose chunk length is not the task's
        with stages.stage(f"evaluation of the SFT start ({cfg.eval_trials} trials per prompt)"):
            sft_eval = evaluate(policy, task, cfg.eval_trials, steps=cfg.rollout.flow_steps, progress=progress,
                                make_env=build.env)
    log(f"SFT start: {sft_eval.successes}/{sft_eval.trials} successes")
    if wraps(cfg, policy):
        checkpoint, policy = wrap_flow_start(cfg, policy, run / "start" / "policy")  # EXPO-FT: the SFT policy is its base
        log(f"{cfg.variant} start: the SFT flow policy as base, a fresh edit policy and selector; {checkpoint}")
    return checkpoint, policy, sft_eval


def wraps(cfg: TrainConfig, policy) -> bool:
    """True when the run's actor is made around this (flow) start (EXPO-FT)."""
    got = getattr(getattr(policy, "actor", None), "config", None)
    return bool(cfg.start_actor and cfg.start_actor.wraps_flow_base and got is not None and got.kind == "flow")


def wrapped_config(cfg: TrainConfig, flow: PolicyConfig) -> PolicyConfig:
    """The policy config of a start made around a flow policy of config ``flow`` (``start_actor.wraps_flow_base``):
    the base keeps the flow actor's sizes, the rest is the variant's, the selector the learner's critic."""
    want = cfg.start_actor
    actor = dataclasses.replace(flow.actor, kind=want.kind, candidates=want.candidates, edit_scale=want.edit_scale,
                                init_temperature=want.init_temperature)
    return dataclasses.replace(flow, actor=actor, selector=cfg.learner.critic)


def wrap_flow_start(cfg: TrainConfig, flow: Policy, directory: Path) -> tuple[Path, Policy]:
    """EXPO-FT's start, saved: the SFT flow actor as its base (its sizes and weights), a fresh edit policy reading
    the base's input statistics, and a selector critic of the learner's critic sizes."""
    policy = Policy.build(flow.task, flow.chunk_len, wrapped_config(cfg, flow.config), encoder=flow.encoder,
                          state_dim=flow.state_dim, seed=cfg.seed)
    policy.actor.base.load_state_dict(flow.actor.state_dict())
    policy.actor.init_edit_statistics()
    return policy.save(directory).resolve(), policy


def check_start_actor(cfg: TrainConfig, policy, checkpoint: Path) -> None:
    """A baseline with a policy of its own (``start_actor``: HIL-SERL's Gaussian) refuses another's checkpoint, and
    an objective that trains one kind of actor (``actor_kind``) a start of another kind."""
    want = cfg.start_actor
    got = getattr(getattr(policy, "actor", None), "config", None)
    if wraps(cfg, policy):
        got = dataclasses.replace(got, kind=want.kind)  # the actor the run will train from this start
    if want is not None and got is not None and (got.kind, got.chunk_len) != (want.kind, want.chunk_len):
        raise ValueError(f"{checkpoint} holds a {got.kind} actor (chunk length {got.chunk_len or 'the task H'}), but "
                         f"{cfg.variant} trains a {want.kind} actor (chunk length {want.chunk_len or 'the task H'}) from "
                         f"its own start: drop --sft-checkpoint (the demos are recorded and the start is built in the "
                         "run directory), or pass a start an earlier run of this variant made (RUN_DIR/sft/policy)")
    why = actor_mismatch(cfg.learner.actor_objective, getattr(got, "kind", None))  # a user's actor config has none
    if why:
        raise ValueError(f"{checkpoint}: {why}")