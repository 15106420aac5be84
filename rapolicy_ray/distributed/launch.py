"""Orchestration of an online RAPolicy run on Ray (its Ray wrappers: ``remote.py``).

The driver creates the WeightStore, ReplayActor, Coordinator and
RolloutActor(s) (long-lived: actors made inside train workers would die with
the worker group), starts rollout, runs ``TorchTrainer.fit()`` in a thread,
logs to MLflow from here every few seconds, stops everything at the budget,
and evaluates the final policy.
"""

from __future__ import annotations

import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..config.builder import Builder
from ..config.train_config import TrainConfig
from ..core.clock import RobotClock, simulated_wall_s
from ..core.storage import RunRoot
from ..core.metrics import INTERVENTION_RATE, SUCCESS_RATE, RunLog, Window
from ..core.wire import decode
from ..envs import PROPRIO_DIM
from ..replay.schema import Dims
from . import services
from .remote import ray_actors, start_periodic_eval
from .robot_watch import RobotLost, RobotWatch
from .run_files import damage_report, read_progress, write_json, write_progress
from .where import on_driver_node, record

#: Seconds between the driver's looks at the robot clock for a due periodic evaluation.
PERIODIC_POLL_S = 0.5
#: Seconds between the driver's writes of the run record, clocks and MLflow file to a run root on a store.
SYNC_EVERY_S = 30.0


class OnlineRun:
    """One online phase: actors up, learning and rollout concurrent, budget, final evaluation.

    ``resume``: rebuild the replay from ``run_dir/replay``, restore the learner
    from its last checkpoint (Ray Train: same run name and storage path), start
    rollout after the last recorded seeds and the clocks where they stopped.
    ``operator``: a callable ``(env, seed) -> Operator`` instead of the simulated
    operator of ``cfg.operator`` (a person's device on a robot).
    ``root``: the run root when it is on an object store (``run_dir`` its local copy): the replay's sealed shards
    and the learner's checkpoints go there, the clocks every ``SYNC_EVERY_S``.
    """

    def __init__(self, cfg: TrainConfig, run_dir, policy_dir, tracker=None, resume: bool = False, log=print,
                 operator=None, root: RunRoot | None = None):
        # Absolute: Ray Train workers and actors do not share the driver's working directory.
        self.cfg, self.run_dir, self.policy_dir = cfg, Path(run_dir).resolve(), Path(policy_dir).resolve()
        self.tracker, self.resume, self.log = tracker, resume, log
        #: The metrics every mode logs while it runs (its episode count set once a resume knows its own).
        self.run_log = RunLog(tracker)
        self.root = root or RunRoot.of(self.run_dir)
        self._next_sync = time.time() + SYNC_EVERY_S
        # Actors and train workers on other nodes fetch the run's checkpoints from a store's root (Builder.policy).
        self.builder = Builder(cfg, operator_factory=operator, root=self.root if self.root.remote else None)
        self.history: list[dict] = []
        self.learner_history: list[dict] = []
        #: One entry per train worker start: rank, pid, device, restored_from (None: a fresh learner).
        self.learner_starts: list[dict] = []
        self.counts: dict[str, int] = {}
        #: The periodic evaluation's driver side (made by start(); None when the config turns it off).
        self.periodic = None
        self.before = {"online_s": 0.0, "robot_s": 0.0, "episodes": 0, "groups": 0}
        #: Episodes the replay files held when rollout started (offline demos, a resumed run's): the progress
        #: file counts the recorded episodes from it, which a later resume checks the files against.
        self.recorded_base = 0

    def start(self, dims: Dims, initial: list | None = None) -> None:
        """Actors up and rollout going; ``initial`` episodes (offline demos) are in replay before rollout starts."""
        import ray

        from ..rollout.worker import RolloutConfig

        store_cls, replay_cls, coord_cls, rollout_cls = ray_actors()
        cfg = self.cfg
        self.names = names = services.ServiceNames.for_new_run()
        here = on_driver_node()  # the replay's shards on the driver's disk (where.py)
        self.store = store_cls.options(name=names.store, **here).remote()
        # A crashed replay actor comes back from its shards (on a store's root: on any node that offers its
        # placement's resources); calls in flight are retried on the new one.
        placed = cfg.replay_placement.actor_options() if cfg.replay_placement is not None else here
        self.replay = replay_cls.options(
            name=names.replay, max_restarts=cfg.replay_max_restarts, **placed,
            max_task_retries=-1 if cfg.replay_max_restarts else 0,
        ).remote(self.builder, dims, str(self.run_dir / "replay"), self.resume, self.root.mirror("replay"),
                 names.coordinator)
        first = {}
        if self.resume:
            progress = read_progress(self.run_dir)
            self.before.update(progress)
            self.before["episodes"] = ray.get(self.replay.sizes.remote())["episodes"]
            recovery = ray.get(self.replay.recovery.remote())
            self.recorded_base = recovery["episodes_read"]
            counts, lines = damage_report(recovery, progress.get("episodes"))
            self.counts.update(counts)
            for line in lines:  # the driver's console, not only a replay worker's log
                self.log(line)
            if self.tracker and counts["replay_damaged_files"]:
                self.tracker.metric("replay/damaged_files", counts["replay_damaged_files"], 0)
                self.tracker.metric("replay/episodes_skipped", counts["replay_episodes_skipped"] or 0, 0)
            # Episode k of robot r resets with seed + 1000 r + k: carry on after the last recorded k.
            first = {r: s - cfg.seed - 1000 * r + 1 for r, s in ray.get(self.replay.last_seeds.remote()).items()}
            self.log(f"resuming: {self.before['episodes']} episodes in replay, "
                     f"{self.before['online_s'] / 60:.1f} online minutes so far")
        if initial and not self.resume:  # on resume they are in the recovered replay already
            ray.get([self.replay.add_episode.remote(ep) for ep in initial])
            self.recorded_base = len(initial)
            self.log(f"replay initialised with {len(initial)} offline demonstrations")
        rows = ray.get(self.replay.online_size.remote())  # offline demos, or a resumed run's replay
        limit = cfg.budget.robot_minutes * 60 if cfg.budget.robot_minutes is not None else None
        clock = RobotClock(cfg.robot_seconds_per_group, cfg.learner.batch_size, limit, self.before["robot_s"], rows)
        self.coordinator = coord_cls.options(name=names.coordinator, **here).remote(first, clock)
        # A crashed rollout actor is restarted by Ray, and its pending run() call retried there.
        opts = {**cfg.rollout_placement.actor_options(), "max_restarts": cfg.rollout_max_restarts,
                "max_task_retries": -1 if cfg.rollout_max_restarts else 0}
        self.rollouts = []
        for r in range(cfg.rollout_actors):
            rcfg = RolloutConfig(**{**asdict(cfg.rollout), "robot_id": r})
            self.rollouts.append(rollout_cls.options(**opts).remote(
                self.builder, cfg.task, str(self.policy_dir), rcfg, names, cfg.seed, str(self.run_dir)))
        self.rollout_runs = [a.run.remote() for a in self.rollouts]
        self.watch = RobotWatch(self.rollouts, cfg.rollout_placement.resources, cfg.robot_lost_after_s,
                                f"go on with `rapolicy train --resume {self.root.uri}`", self.log)
        self.run_log.episodes = self.before["episodes"]
        self.periodic = start_periodic_eval(self.builder, self.policy_dir, self.store, self.run_log, self.log,
                                            self.before["robot_s"])

    def run(self) -> dict:
        import ray

        t_start = time.time() - self.before["online_s"]  # a resumed run's clock goes on
        fit_result: dict = {}

        def fit():
            from .train_loop import torch_trainer

            try:
                fit_result["result"] = torch_trainer(self).fit()
            except Exception as e:  # surfaced below, after everything is stopped
                fit_result["error"] = e

        thread = threading.Thread(target=fit, name="torchtrainer-fit", daemon=True)
        thread.start()
        # groups: the learner's own counter (a restored learner goes on from its checkpoint's), never below the run's.
        totals = {"episodes": 0, "robot_s": self.before["robot_s"], "groups": self.before["groups"], "version": 0}
        budget = self.cfg.budget
        next_log = time.time() + self.cfg.log_every_s
        lost = None  # a robot that did not come back (robot_watch.py): the run ends as a budget does, then says so
        while thread.is_alive():
            # The periodic evaluation follows the robot clock (every decision), not the finished episodes.
            thread.join(timeout=min(PERIODIC_POLL_S, self.cfg.log_every_s))
            if lost is None:
                lost = self._watch_robots()
            if self.periodic is not None:
                robot_s = ray.get(self.coordinator.clock_snapshot.remote())["robot_s"]
                self.periodic.poll(robot_s, time.time() - t_start)
            if time.time() < next_log and thread.is_alive():
                continue
            next_log = time.time() + self.cfg.log_every_s
            self._drain(t_start, totals)
            online_min = (time.time() - t_start) / 60
            # Robot time is the clock's to end (rollout stops at it, the learner once its groups cover it).
            over = budget.online_minutes is not None and online_min >= budget.online_minutes
            if over:
                ray.get(self.coordinator.stop.remote())
        ray.get(self.coordinator.stop.remote())
        for r in self.watch.lost():  # its loop's call would wait for a restart that no node can take
            ray.kill(self.rollouts[r], no_restart=True)
        self._join_rollout()
        self._drain(t_start, totals)
        if self.root.remote:  # every recorded episode on the store, not only the sealed shards
            ray.get(self.replay.seal.remote())
        if "error" in fit_result:
            raise fit_result["error"]
        totals["online_s"] = time.time() - t_start
        clock = ray.get(self.coordinator.clock_snapshot.remote())
        # Every executed decision, the budget's last (unrecorded) partial episode included.
        totals["robot_s"] = max(totals["robot_s"], clock["robot_s"])
        # The clocks as the run ends (a resume reads them to know what budget is spent).
        write_progress(self.run_dir, totals["online_s"], totals["robot_s"], totals["groups"],
                       self.recorded_base + totals["episodes"])
        if lost is not None:
            raise lost
        totals["pace"] = {**clock, "robot_seconds_per_group": self.cfg.robot_seconds_per_group}
        # Learning overlaps the robot: the simulated wall is robot time (core/clock.py; issue 16).
        totals["sim_wall_s"] = simulated_wall_s("concurrent", totals["robot_s"], clock["groups"],
                                                self.cfg.robot_seconds_per_group, clock["origin_s"] or 0.0)
        if self.periodic is not None:
            totals["periodic_eval"] = self.periodic.finish()
        totals.update(self._totals_extra())
        return totals

    def _watch_robots(self) -> RobotLost | None:
        """The robot watch's reports; a robot given up on stops the run (the error, raised once it has ended)."""
        import ray

        try:
            self.watch.poll()
        except RobotLost as e:
            self.log(str(e))
            ray.get(self.coordinator.stop.remote())
            return e
        return None

    def _join_rollout(self) -> None:
        """Wait for every rollout loop; one whose actor is gone for good is logged, not fatal."""
        import ray

        for r, ref in enumerate(self.rollout_runs):
            try:
                ray.get(ref)
            except ray.exceptions.RayActorError as e:
                self.log(f"rollout actor {r} died and was not restarted: {type(e).__name__}")
                self.counts["rollout_lost"] = self.counts.get("rollout_lost", 0) + 1

    def _totals_extra(self) -> dict:
        """Counters for the summary: dropped episodes, restarts, what replay holds, where the learner began."""
        import ray

        rank0 = [s for s in self.learner_starts if s["rank"] == 0]
        return {**self.counts, "learner_restarts": max(0, len(rank0) - 1),
                "learner_restored_from": [s["restored_from"] for s in rank0],
                "replay_episodes": ray.get(self.replay.sizes.remote())["episodes"],
                "episodes_before": self.before["episodes"]}

    def _drain(self, t_start: float, totals: dict) -> None:
        import ray

        (learner, rollout), (events, counts) = ray.get([self.coordinator.drain.remote(),
                                                        self.coordinator.drain_events.remote()])
        self.counts.update(counts)
        for e in events:
            self.log(e)
        now = time.time() - t_start
        win = Window()
        for s in rollout:
            win.add(s)
            totals["episodes"] += 1
            totals["robot_s"] += s["robot_seconds"]
            totals["version"] = max(totals["version"], max(s["policy_versions"] or [0]))
            self.history.append({**s, "online_s": s["time"] - t_start, "robot_total_s": totals["robot_s"]})
        learner = [m for m in learner if not self._learner_event(m)]
        for m in learner:
            totals["groups"] = int(m["learner/groups"])
            self.learner_history.append({**m, "online_s": m["time"] - t_start})
        self._log_window(now, totals, win, learner)
        write_progress(self.run_dir, now, totals["robot_s"], totals["groups"], self.recorded_base + totals["episodes"])
        if self.root.remote and time.time() >= self._next_sync:
            self.root.sync()
            self._next_sync = time.time() + SYNC_EVERY_S
        recent = Window.of(self.history[-20:])
        rates = recent.rates() if recent.episodes else {SUCCESS_RATE: np.nan, INTERVENTION_RATE: np.nan}
        sr, ir = rates[SUCCESS_RATE], rates[INTERVENTION_RATE]
        last = self.periodic.last if self.periodic is not None else None
        ev = f" | eval {last['successes']}/{last['trials']} at v{last['version']}" if last else ""
        self.log(f"online {int(now // 60):02d}:{int(now % 60):02d} | episodes {totals['episodes']} | "
                 f"SR {sr:.0%} IR {ir:.0%} (last {recent.episodes}) | groups {totals['groups']} | "
                 f"policy v{totals['version']} | robot {totals['robot_s'] / 60:.1f} min{ev}")

    def _learner_event(self, m: dict) -> bool:
        """Log a learner's error or (re)start message; True when ``m`` was one (not a group's metrics)."""
        if "learner/error" in m:
            self.log(f"learner stopped: {m['learner/error']}")
            if self.tracker:
                self.tracker.tag("learner_error", m["learner/error"])
            return True
        if "learner/started" in m:
            start = {"rank": int(m["learner/started"]), "pid": m["learner/pid"], "device": m["learner/device"],
                     "restored_from": m["learner/restored_from"], "node": m.get("learner/node")}
            self.learner_starts.append(start)
            self._record_placement()
            if start["rank"] == 0:
                where = "fresh" if start["restored_from"] is None else f"restored at group {start['restored_from']}"
                self.log(f"learner started on {start['device']} ({where}, {self.cfg.learner_workers} workers)")
            return True
        return False

    def _record_placement(self) -> None:
        """Where the run's processes are (RUN_DIR/placement.json), again at each learner worker's (re)start: the
        learner's nodes are each rank's latest."""
        latest = {s["rank"]: s["node"] for s in self.learner_starts}
        actors = {"replay": self.replay, "weights": self.store, "coordinator": self.coordinator,
                  **{f"rollout-{r}": a for r, a in enumerate(self.rollouts)}}
        record(self.run_dir, actors, [latest[r] for r in sorted(latest)], self.log)

    def _log_window(self, now: float, totals: dict, win: Window, learner: list[dict]) -> None:
        t = self.tracker
        if t is None:
            return
        paced = self.cfg.robot_seconds_per_group is not None  # paced: the simulated wall is robot time
        self.run_log.window(win, now, totals["robot_s"], totals["robot_s"] if paced else None)
        # Faults, as running counts: episodes dropped (actor crash or operator/env error) and restarts.
        rank0 = sum(s["rank"] == 0 for s in self.learner_starts)
        for k, v in (("rollout/dropped_episodes", self.counts.get("dropped_episodes", 0)),
                     ("rollout/restarts", self.counts.get("rollout_restarts", 0)),
                     ("learner/restarts", max(0, rank0 - 1))):
            t.metric(k, v, int(now))
        self.run_log.groups(learner)
        t.flush()

    def final_weights(self):
        import ray

        got = ray.get(self.store.latest.remote(0))
        if got is None:
            return 0, None
        version, refs, _ = got
        return version, decode(ray.get(refs[0]))  # float32 (the last group's, unless it went bad: then as sent)

    def shutdown(self) -> None:
        import ray

        extra = [self.periodic.actor] if self.periodic is not None else []
        for a in self.rollouts + [self.replay, self.store, self.coordinator] + extra:
            ray.kill(a)


__all__ = ["PROPRIO_DIM", "OnlineRun", "write_json"]
