"""Sequential mode: the same components in collect-then-train rounds (the comparison the paper argues against).

Each round: the robot collects ``episodes_per_round`` episodes with the
current policy (learning idle), then the learner runs ``groups_per_round``
update groups on the replay (the robot idle), then the new weights are
deployed. Same RolloutWorker, ReplayBuffer, Learner and losses as the
concurrent system; no Ray, so the idle time is plain to see. On the robot
clock its simulated wall time is robot time plus every group's
``robot_seconds_per_group`` (core/clock.py); the concurrent run's is robot time.
"""

from __future__ import annotations

import time
from dataclasses import asdict

from ..config.builder import Builder
from ..config.train_config import TrainConfig
from ..core.clock import simulated_wall_s
from ..core.metrics import RunLog, Window
from ..core.spaces import PROPRIO_DIM
from ..replay.schema import Dims
from ..rollout.worker import RolloutWorker
from .periodic_eval import Evaluator, record


def run_sequential(cfg: TrainConfig, policy_dir, run_dir, log=print, initial: list | None = None,
                   run_log: RunLog | None = None) -> dict:
    """Rounds until the budget (online minutes, robot minutes or groups); returns the episode and learner histories.

    The simulated wall clock (``core/clock.py``) runs on with the robot's seconds while it collects and with
    ``robot_seconds_per_group`` per group while it stands still; the periodic evaluation follows robot time.
    ``run_log`` gets each round's episodes, groups and evaluation as the round ends (the concurrent run's metrics).
    """
    run_log = run_log or RunLog(None)
    build, seq = Builder(cfg), cfg.sequential
    policy = build.policy(policy_dir, task=cfg.task)
    env = build.env(cfg.task, policy)
    replay = build.replay(Dims(policy.feature_dim, PROPRIO_DIM, policy.chunk_len, policy.action_dim),
                          f"{run_dir}/replay")
    for ep in initial or ():  # offline demonstrations, as the concurrent run's replay starts with them
        replay.add_episode(ep)
    worker = RolloutWorker(env, policy, build.operator(env, cfg.seed), cfg.rollout, sink=replay.add_episode,
                           seed=cfg.seed, recorder=build.recorder(env, run_dir))
    learner = build.learner(policy)
    evals = RoundEvaluation(cfg, policy_dir, log, run_log)
    per_group = cfg.robot_seconds_per_group
    t0, robot_s, history, learner_history, episodes = time.time(), 0.0, [], [], 0
    n_batches = cfg.learner.critic_updates + cfg.learner.actor_updates
    b = cfg.budget

    def wall() -> float | None:
        return simulated_wall_s("sequential", robot_s, learner.groups, per_group)

    def training_over() -> bool:
        return ((b.online_minutes is not None and (time.time() - t0) / 60 >= b.online_minutes)
                or (b.groups is not None and learner.groups >= b.groups))

    def robot_over() -> bool:  # the robot-minute budget ends collection; the round's training still runs
        return b.robot_minutes is not None and robot_s / 60 >= b.robot_minutes

    while not (training_over() or robot_over()):
        round_s, first_episode, first_group = 0.0, len(history), len(learner_history)
        for _ in range(seq.episodes_per_round):
            if robot_over():
                break
            _, stats = worker.run_episode(cfg.seed + episodes)
            episodes += 1
            robot_s += stats.robot_seconds
            round_s += stats.robot_seconds
            # The episode's whole report, as a concurrent run's history keeps it (take-over reasons included).
            history.append({**asdict(stats), "online_s": time.time() - t0, "robot_total_s": robot_s,
                            "sim_wall_s": wall(), "autonomous": stats.autonomous_success})
        for _ in range(seq.groups_for(round_s, per_group)):
            if replay.online_size < cfg.learner.batch_size or training_over():
                break
            g0 = time.perf_counter()
            replay.begin_group()
            m = learner.update_group(replay.sample(n_batches, cfg.learner.batch_size, cfg.learner.demo_shares()))
            # time/group_s as the concurrent learner measures it: sampling and update (no waiting here).
            learner_history.append({**m, "time/group_s": time.perf_counter() - g0, "online_s": time.time() - t0,
                                    "replay/online_size": replay.online_size, "replay/demo_size": replay.demo_size})
        worker.version = learner.groups  # deploy: the actor is shared, the version moves
        if len(history) > first_episode:  # the round's episodes, at the last one's clocks
            last = history[-1]
            run_log.window(Window.of(history[first_episode:]), last["online_s"], last["robot_total_s"],
                           last["sim_wall_s"])
        run_log.groups(learner_history[first_group:])
        run_log.flush()
        evals.after_round(policy, learner.groups, robot_s, wall(), time.time() - t0)
        log(f"sequential: {episodes} episodes, {learner.groups} groups, {(time.time() - t0) / 60:.1f} min")
    return {"episodes": episodes, "groups": learner.groups, "robot_s": robot_s, "online_s": time.time() - t0,
            "sim_wall_s": wall(), "history": history, "learner_history": learner_history, "policy": policy,
            "periodic_eval": evals.results}


class RoundEvaluation:
    """The periodic evaluation of a sequential run: after the round in which robot time crossed the next mark,
    the deployed weights on the evaluation seeds (no exploration noise; no robot time), as the concurrent run's."""

    def __init__(self, cfg: TrainConfig, policy_dir, log=print, run_log: RunLog | None = None):
        pe = cfg.periodic_eval
        self.every_s = None if pe.every_robot_minutes is None else pe.every_robot_minutes * 60
        self.next_s = self.every_s
        self.evaluator = None if self.every_s is None else Evaluator(Builder(cfg), str(policy_dir), cfg.task,
                                                                     pe.trials, cfg.rollout.flow_steps)
        self.log, self.results, self.run_log = log, [], run_log or RunLog(None)

    def after_round(self, policy, version: int, robot_s: float, wall_s: float | None, online_s: float) -> None:
        if self.every_s is None or robot_s < self.next_s:
            return
        state = {k: v.detach().cpu().numpy() for k, v in policy.actor_state_dict().items()}  # as published
        self.results.append(record(self.evaluator.evaluate(version, state), robot_s, online_s, wall_s, self.log))
        self.run_log.evaluation(self.results[-1])
        while self.next_s <= robot_s:
            self.next_s += self.every_s
