"""What the variant tests share: tiny shapes, a tiny learner per variant, batches shaped as the replay's."""

import dataclasses

import numpy as np
import torch

from rapolicy_ray.policy.critic import CriticConfig
from rapolicy_ray.learner.learner import Learner, LearnerConfig, to_torch
from rapolicy_ray.method.losses import Behaviour, LossConfig
from rapolicy_ray.policy.actor import FlowActor
from rapolicy_ray.policy.config import ActorConfig
from rapolicy_ray.policy.expo import ExpoActor
from rapolicy_ray.policy.gaussian import GaussianActor
from rapolicy_ray.config.train_config import TrainConfig
from rapolicy_ray.config.variants import apply_variant

F, P, H, A, B = 6, 4, 3, 2, 16
CFG = LossConfig()
#: The rollout's sigma, discount and Euler steps the losses use (RolloutConfig takes its defaults from it).
BEHAVIOUR = Behaviour()
SMALL = {"critic": CriticConfig(hidden=32, chunk_hidden=16), "lr": 3e-3, "batch_size": B, "critic_updates": 4,
         "actor_updates": 2, "critic_warmup": 6}


def make_actor(seed=0):
    torch.manual_seed(seed)
    return FlowActor(F, P, H, A, ActorConfig(hidden=32, blocks=1, time_dim=8))


def learner_for(variant: str) -> Learner:
    """The variant's learner on tiny networks; a baseline with a policy of its own (hil-serl) gets that actor."""
    cfg = apply_variant(TrainConfig(learner=LearnerConfig(**SMALL)), variant)
    actor = make_actor()
    if cfg.start_actor is not None:  # the test's chunks (H), the actor's kind, tiny
        torch.manual_seed(0)
        small = dataclasses.replace(cfg.start_actor, hidden=32, blocks=1, time_dim=8, chunk_len=None)
        actor = (ExpoActor(F, P, H, A, small, cfg.learner.critic) if small.kind == "expo"
                 else GaussianActor(F, P, H, A, small))
    return Learner(actor, F, P, cfg.learner, seed=0, behaviour=cfg.rollout.behaviour)


def sample_like(rng, n, batch=B, demo=0.5):
    """(n, batch, ...) batches with every column ``ReplayBuffer.sample`` returns; the first rows are demo rows."""
    shape = (n, batch)
    is_demo = np.zeros(shape, bool)
    is_demo[:, :int(batch * demo)] = True
    f32 = np.float32
    return {"features": rng.standard_normal((*shape, F)).astype(np.float16),
            "proprio": rng.standard_normal((*shape, P)).astype(f32),
            "actions": rng.uniform(-1, 1, (*shape, H, A)).astype(f32),
            "latents": rng.standard_normal((*shape, H, A)).astype(f32),
            "chunk_return": np.where(rng.random(shape) < 0.3, 10.0, 0.0).astype(f32),
            "done": rng.random(shape) < 0.3,
            "next_features": rng.standard_normal((*shape, F)).astype(np.float16),
            "next_proprio": rng.standard_normal((*shape, P)).astype(f32),
            "intervened": is_demo[..., None] & (rng.random((*shape, H)) < 0.5),
            "policy_version": np.zeros(shape, np.int64), "step": np.zeros(shape, np.int32),
            "episode_id": np.zeros(shape, np.int64), "task_id": np.zeros(shape, np.int16),
            "robot_id": np.zeros(shape, np.int16), "success": np.zeros(shape, bool),
            "length": np.full(shape, 100, np.int32), "seed": np.zeros(shape, np.int64), "is_demo": is_demo,
            "summons": rng.random(shape) < 0.2, "summons_soon": rng.random(shape) < 0.4,
            "summons_own": rng.random(shape) < 0.1}


def one(batches, i=0):
    return to_torch({k: v[i] for k, v in batches.items()})


def count_calls(actor: FlowActor, log: list) -> None:
    """Record (features, rows) of every velocity-net evaluation of ``actor``, then run it."""
    inner = actor.predict_chunk

    def counted(features, proprio, x, tau):
        log.append((features.detach().clone(), x.shape[0]))
        return inner(features, proprio, x, tau)

    actor.predict_chunk = counted


def params(module):
    return [p.detach().clone() for p in module.parameters()]


def changed(before, module) -> bool:
    return not all(torch.equal(a, b) for a, b in zip(before, module.parameters()))
