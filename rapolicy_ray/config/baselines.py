"""The published baselines of the paper's Table I as configs of the same framework (docs/BASELINES.md).

Unlike the SPEC §5 comparisons (``variants.py``, one change each), a baseline is another algorithm and
may change several fields; each still only names objectives and sizes, so the learner, rollout and replay
run it without knowing its name. ``variants.VARIANTS`` lists these beside the comparisons, so
``--variant aloe`` (``hil-serl``, ``expo-ft``) and the sweeps pick them like any other.
"""

from __future__ import annotations

from dataclasses import replace

from ..policy.config import ActorConfig
from .train_config import TrainConfig

#: ALOE's ensemble: "K critics" with a conservative aggregate (the paper gives neither K nor the rule):
#: 5 heads, mean - 1 std (about the min of 4 normal draws; the method's min of 2 is mean - 1 std too).
ALOE_ENSEMBLE = 5


def aloe(cfg: TrainConfig) -> TrainConfig:
    """ALOE (Yang et al. 2026): off-policy evaluation of the current policy by chunk-level TD with a
    conservative ensemble (the critic bootstraps from the policy's chunk at s_{t+1}), advantage-weighted
    flow matching against that policy's value; run concurrently, as the paper ran it."""
    critic = replace(cfg.learner.critic, ensemble=ALOE_ENSEMBLE, aggregate="mean-minus-std", aggregate_k=1.0)
    return cfg.replace(learner=replace(cfg.learner, actor_objective="aloe", q_target="predicted-action",
                                       critic=critic))


#: HIL-SERL's policy: a tanh-Gaussian on two layers of 256 (LayerNorm, tanh), one action per control step.
HIL_SERL_ACTOR = ActorConfig(kind="gaussian", hidden=256, chunk_len=1, init_temperature=0.01)


def hil_serl(cfg: TrainConfig) -> TrainConfig:
    """HIL-SERL (Luo et al. 2024): SAC from scratch on a Gaussian policy acting one step at a time, the critic's
    target at a' ~ pi(s'), RLPD's 50:50 online/demo batches (the replay's own), the demos and every intervention
    in the demo buffer and no fastest-success rows, two critic updates per actor update and two critic updates
    per recorded transition (40 per group of 2 robot s at 10 Hz), batch 256; explores through its own policy
    (no added rollout noise), no critic warm-up."""
    learner = replace(cfg.learner, actor_objective="sac", q_target="predicted-action", batch_size=256,
                      critic_updates=40, actor_updates=20, critic_warmup=0)
    return cfg.replace(learner=learner, rollout=replace(cfg.rollout, sigma=0.0), start_actor=HIL_SERL_ACTOR,
                       start_sft_steps=0, offline_demos=True, fastest_successes=0)


#: EXPO-FT's ensemble: 10 heads read as min over a random 2 in EXPO; here mean - 0.56 std, the expected minimum
#: of 2 normal draws (a deterministic rule: the learner's checkpoints replay exactly).
EXPO_ENSEMBLE, EXPO_K = 10, 0.56


def expo_ft(cfg: TrainConfig) -> TrainConfig:
    """EXPO-FT (Dong et al. 2026): the SFT flow policy as base, kept close to the data by behaviour cloning on
    successful and demo rows; a Gaussian edit policy adding at most 0.2 to each entry of a chunk, trained to
    raise Q; the executed chunk the highest-Q of 8 base and 8 edited candidates; the critic's target at that
    selection at s_{t+1} (cached, refreshed after each policy update). 20 critic steps per actor step, as EXPO's
    UTD of 20; exploration through the edit and the selection (no added rollout noise)."""
    critic = replace(cfg.learner.critic, ensemble=EXPO_ENSEMBLE, aggregate="mean-minus-std", aggregate_k=EXPO_K)
    learner = replace(cfg.learner, actor_objective="expo", q_target="predicted-action", critic=critic,
                      actor_updates=1)
    base = cfg.base_preset().policy.actor  # the base keeps the SFT actor's sizes
    actor = replace(base, kind="expo", candidates=8, edit_scale=0.2, init_temperature=1.0)
    return cfg.replace(learner=learner, rollout=replace(cfg.rollout, sigma=0.0), start_actor=actor)


#: Baselines by name (the names of ``--variant``).
BASELINES = {"aloe": aloe, "hil-serl": hil_serl, "expo-ft": expo_ft}
