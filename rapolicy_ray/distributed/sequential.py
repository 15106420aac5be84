"""Sequential mode: the same components in collect-then-train rounds (the comparison the paper argues against).

Each round: the robot collects ``episodes_per_round`` episodes with the
current policy (learning idle), then the learner runs ``groups_per_round``
update groups on the replay (the robot idle), then the new weights are
deployed. Same RolloutWorker, ReplayBuffer, Learner and losses as the
concurrent system; no Ray, so the idle time is plain to see.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..config.builder import Builder
from ..config.train_config import TrainConfig
from ..core.spaces import PROPRIO_DIM
from ..replay.schema import Dims
from ..rollout.worker import RolloutWorker


@dataclass(frozen=True)
class SequentialConfig:
    """Round shape of the sequential baseline."""

    #: Episodes collected per round.
    episodes_per_round: int = 10
    #: Update groups trained per round.
    groups_per_round: int = 40


def run_sequential(cfg: TrainConfig, seq: SequentialConfig, policy_dir, run_dir, log=print,
                   initial: list | None = None) -> dict:
    """Rounds until the budget (online minutes, robot minutes or groups); returns the episode and learner histories."""
    build = Builder(cfg)
    policy = build.policy(policy_dir, task=cfg.task)
    env = build.env(cfg.task, policy)
    replay = build.replay(Dims(policy.feature_dim, PROPRIO_DIM, policy.chunk_len, policy.action_dim),
                          f"{run_dir}/replay")
    for ep in initial or ():  # offline demonstrations, as the concurrent run's replay starts with them
        replay.add_episode(ep)
    worker = RolloutWorker(env, policy, build.operator(env, cfg.seed), cfg.rollout, sink=replay.add_episode,
                           seed=cfg.seed)
    learner = build.learner(policy)
    t0, robot_s, history, learner_history, episodes = time.time(), 0.0, [], [], 0
    n_batches = cfg.learner.critic_updates + cfg.learner.actor_updates
    b = cfg.budget

    def over() -> bool:
        return ((b.online_minutes is not None and (time.time() - t0) / 60 >= b.online_minutes)
                or (b.robot_minutes is not None and robot_s / 60 >= b.robot_minutes)
                or (b.groups is not None and learner.groups >= b.groups))

    while not over():
        for _ in range(seq.episodes_per_round):
            _, stats = worker.run_episode(cfg.seed + episodes)
            episodes += 1
            robot_s += stats.robot_seconds
            history.append({"online_s": time.time() - t0, "robot_total_s": robot_s, "autonomous":
                            stats.autonomous_success, "intervened": stats.intervened,
                            "policy_versions": stats.policy_versions})
        for _ in range(seq.groups_per_round):
            if replay.online_size < cfg.learner.batch_size or over():
                break
            g0 = time.perf_counter()
            replay.begin_group()
            m = learner.update_group(replay.sample(n_batches, cfg.learner.batch_size))
            # time/group_s as the concurrent learner measures it: sampling and update (no waiting here).
            learner_history.append({**m, "time/group_s": time.perf_counter() - g0, "online_s": time.time() - t0,
                                    "replay/online_size": replay.online_size, "replay/demo_size": replay.demo_size})
        worker.version = learner.groups  # deploy: the actor is shared, the version moves
        log(f"sequential: {episodes} episodes, {learner.groups} groups, {(time.time() - t0) / 60:.1f} min")
    return {"episodes": episodes, "groups": learner.groups, "robot_s": robot_s, "online_s": time.time() - t0,
            "history": history, "learner_history": learner_history, "policy": policy}
