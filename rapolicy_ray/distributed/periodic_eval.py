"""Noise-free evaluation while the policy learns (as RLlib's evaluation interval, SB3's EvalCallback).

Every ``PeriodicEval.every_robot_minutes`` of robot time, an evaluation actor
takes the newest published weights and runs the project's unseen evaluation
seeds with exploration noise off, in simulation. It uses no robot time: the
robot clock (SPEC §8) does not wait for it, and it never holds the rollout
or the learner. The result goes to MLflow (``eval/success_rate`` with its
Wilson interval, against online seconds and, as ``robot_time/eval/...``,
robot seconds) and to the console.

``Evaluator`` is the plain class (it runs without Ray); ``PeriodicEvaluation``
is the driver's side, polled from the online loop.
"""

from __future__ import annotations

import time

from ..core.metrics import RunLog
from ..core.wire import decode
from ..core.stats import rate_text, wilson
from ..workflows.evaluate import PeriodicEval


class Evaluator:
    """Loads the run's policy once; evaluates any published actor state on the fixed seeds."""

    def __init__(self, builder, policy_dir: str, task: str, trials: int, flow_steps: int | None = None):
        self.builder = builder
        self.policy = builder.policy(policy_dir, task=task)
        self.task, self.trials, self.flow_steps = task, trials, flow_steps

    def evaluate(self, version: int, state: dict | None) -> dict:
        """``state`` (an actor state dict, None: the loaded policy) on ``trials`` seeds; successes and time."""
        from ..workflows.evaluate import evaluate

        t0 = time.perf_counter()
        if state is not None:
            self.policy.load_actor_state_dict(decode(state))
        result = evaluate(self.policy, self.task, self.trials, steps=self.flow_steps, progress=False,
                          make_env=self.builder.env)
        return {"version": version, "successes": result.successes, "trials": result.trials,
                "wall_s": time.perf_counter() - t0}


def record(r: dict, robot_s: float, online_s: float, sim_wall_s: float | None, log=print) -> dict:
    """An ``Evaluator.evaluate`` result with its clocks and Wilson interval, announced on the console (both modes)."""
    lo, hi = wilson(r["successes"], r["trials"])
    log(f"eval at robot {robot_s / 60:.1f} min (policy v{r['version']}, no exploration noise): "
        f"{rate_text(r['successes'], r['trials'])}")
    return {**r, "robot_s": robot_s, "sim_wall_s": sim_wall_s, "online_s": online_s, "ci_low": lo, "ci_high": hi}


class PeriodicEvaluation:
    """The driver's side: start an evaluation when robot time crosses the next mark, log it when it is back."""

    def __init__(self, config: PeriodicEval, actor, store, run_log: RunLog | None = None, log=print,
                 robot_s0: float = 0.0, paced: bool = False):
        self.every_s = config.every_robot_minutes * 60
        #: On the robot clock the simulated wall is robot time (core/clock.py): results carry it.
        self.paced = paced
        self.actor, self.store, self.run_log, self.log = actor, store, run_log or RunLog(None), log
        self.next_s = robot_s0 + self.every_s
        self.pending = None          # (ref, robot_s, online_s) of the evaluation in flight
        self.results: list[dict] = []

    @property
    def last(self) -> dict | None:
        return self.results[-1] if self.results else None

    def poll(self, robot_s: float, online_s: float) -> None:
        """Collect a finished evaluation; start the next one once robot time has reached its mark."""
        import ray

        if self.pending is not None:
            ready, _ = ray.wait([self.pending[0]], timeout=0)
            if not ready:
                return
            self._collect(ready[0])
        if robot_s < self.next_s:
            return
        got = ray.get(self.store.latest.remote(0))
        if got is None:
            return  # nothing published yet: the learner has not finished a group
        version, refs, _ = got
        self.pending = (self.actor.evaluate.remote(version, refs[0]), robot_s, online_s)
        while self.next_s <= robot_s:  # one evaluation per crossing, however far robot time jumped
            self.next_s += self.every_s

    def finish(self, timeout_s: float = 600.0) -> list[dict]:
        """Wait for the evaluation in flight (it measures weights the run published) and return every result."""
        import ray

        if self.pending is not None:
            ready, _ = ray.wait([self.pending[0]], timeout=timeout_s)
            if ready:
                self._collect(ready[0])
            self.pending = None
        return self.results

    def _collect(self, ref) -> None:
        """The finished evaluation's result, or one line when its weights were lost with a learner that died
        before it ran (weights.py: the store names the learner's own copy)."""
        import ray

        try:
            self._record(ray.get(ref), *self.pending[1:])
        except ray.exceptions.RayError as e:
            self.log(f"periodic evaluation skipped: its weights were lost ({type(e).__name__})")
        self.pending = None

    def _record(self, r: dict, robot_s: float, online_s: float) -> None:
        r = record(r, robot_s, online_s, robot_s if self.paced else None, self.log)
        self.results.append(r)
        self.run_log.evaluation(r)
