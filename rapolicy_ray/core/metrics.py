"""SPEC §6 metric names, and the window of episodes the rollout rates are computed over, defined once.

The paper's SR_i and IR_i (section IV, eq. 12): of the N_i episodes recorded
in interval i, the share that succeeded without any intervention, and the
share with at least one. Every mode (concurrent, sequential) and every reader
(live logging, history replay, the comparison tables) uses these.
"""

from __future__ import annotations

from dataclasses import dataclass, field

SUCCESS_RATE = "rollout/success_rate"
INTERVENTION_RATE = "rollout/intervention_rate"
EPISODES = "rollout/episodes"
#: Prefix of every metric logged a second time against cumulative robot seconds (SPEC §8).
ROBOT_TIME = "robot_time/"
#: Prefix of the rollout and evaluation metrics logged against simulated wall seconds (core/clock.py, issue 16).
SIM_WALL = "sim_wall/"
#: Learner metrics logged per update group (step = group), by prefix.
LEARNER_PREFIXES = ("loss/", "critic/", "actor/", "time/", "replay/")


@dataclass
class Window:
    """Rollout statistics of the episodes between two log lines."""

    episodes: int = 0
    autonomous: int = 0
    intervened: int = 0
    robot_s: float = 0.0
    idle_s: float = 0.0
    pace_wait_s: float = 0.0
    steps: int = 0
    operator_steps: int = 0
    let_pass: int = 0
    latencies: list = field(default_factory=list)
    #: Take-overs by reason.
    reasons: dict = field(default_factory=dict)

    @classmethod
    def of(cls, episodes: list[dict]) -> "Window":
        w = cls()
        for e in episodes:
            w.add(e)
        return w

    def add(self, s: dict) -> None:
        """One episode's report (``EpisodeStats`` as a dict, as both modes keep it in their history)."""
        self.episodes += 1
        self.autonomous += bool(s["autonomous"])
        self.intervened += bool(s["intervened"])
        self.robot_s += s.get("robot_seconds", 0.0)
        self.idle_s += s.get("idle_s", 0.0)
        self.pace_wait_s += s.get("pace_wait_s", 0.0)
        self.steps += s.get("steps", 0)
        self.operator_steps += s.get("operator_steps", 0)
        self.let_pass += s.get("let_pass", 0)
        for why in s.get("takeovers", []):
            self.reasons[why] = self.reasons.get(why, 0) + 1
        if s.get("sync_latency_s") is not None:
            self.latencies.append(s["sync_latency_s"])

    def rates(self) -> dict[str, float]:
        """SR_i and IR_i of this window (needs at least one episode)."""
        return {SUCCESS_RATE: self.autonomous / self.episodes, INTERVENTION_RATE: self.intervened / self.episodes}

    def values(self, episodes: int) -> dict[str, float]:
        """What every mode logs of a window (needs one episode): SR_i and IR_i, ``episodes`` so far, the robot's
        idle and pace-wait time, the operator's share of steps, take-overs (by reason) and let-passes per episode,
        the weight-sync latency."""
        n = self.episodes
        vals = {**self.rates(), EPISODES: episodes, "time/robot_idle_s": self.idle_s,
                "time/robot_idle_fraction": self.idle_s / max(self.robot_s, 1e-9),
                "time/robot_pace_wait_s": self.pace_wait_s,
                "operator/step_share": self.operator_steps / max(self.steps, 1),
                "operator/takeovers_per_episode": sum(self.reasons.values()) / n,
                "operator/let_pass_per_episode": self.let_pass / n}
        for why, k in self.reasons.items():  # take-over reasons over time
            vals[f"operator/takeovers/{why.replace(' ', '_')}"] = k / n
        if self.latencies:
            vals["sync/latency_s"] = sum(self.latencies) / len(self.latencies)
        return vals


def log_learner_group(tracker, m: dict) -> None:
    """One group's losses, times, sizes and instruments at step = its group number (every mode alike)."""
    for k, v in m.items():
        if k.startswith(LEARNER_PREFIXES):  # SPEC §6
            tracker.metric(k, v, int(m["learner/groups"]))


def log_on_clocks(tracker, values: dict, online_s: float, robot_s: float, sim_wall_s: float | None = None) -> None:
    """Each value at step = online seconds, and again against robot seconds (``robot_time/``) and, on the robot
    clock, simulated wall seconds (``sim_wall/``): every mode and reader plots on the same three axes."""
    for k, v in values.items():
        tracker.metric(k, v, int(online_s))
        tracker.metric(ROBOT_TIME + k, v, int(robot_s))
        if sim_wall_s is not None:
            tracker.metric(SIM_WALL + k, v, int(sim_wall_s))


class RunLog:
    """What a run logs while it runs, in every mode (the concurrent driver, launch.OnlineRun, at each drain; the
    sequential one after each round): a window of episodes on the three clocks, each update group at its number,
    each periodic evaluation. ``tracker`` None logs nothing (a run without MLflow)."""

    def __init__(self, tracker, episodes_before: int = 0):
        #: Episodes logged so far (a resumed run's go on from its own): the ``rollout/episodes`` value.
        self.tracker, self.episodes = tracker, episodes_before

    def window(self, win: Window, online_s: float, robot_s: float, sim_wall_s: float | None = None) -> None:
        if self.tracker is None or not win.episodes:
            return
        self.episodes += win.episodes
        log_on_clocks(self.tracker, win.values(self.episodes), online_s, robot_s, sim_wall_s)

    def groups(self, learner: list[dict]) -> None:
        for m in learner if self.tracker is not None else ():
            log_learner_group(self.tracker, m)

    def evaluation(self, r: dict) -> None:
        """A periodic evaluation (``periodic_eval.record``'s dict) against its clocks."""
        if self.tracker is not None:
            log_on_clocks(self.tracker, eval_values(r), r["online_s"], r["robot_s"], r.get("sim_wall_s"))
            self.tracker.flush()

    def flush(self) -> None:
        if self.tracker is not None:
            self.tracker.flush()


def eval_values(r: dict) -> dict:
    """The ``eval/`` metrics of one periodic evaluation (successes, trials, Wilson interval, policy version)."""
    return {"eval/success_rate": r["successes"] / r["trials"], "eval/successes": r["successes"],
            "eval/trials": r["trials"], "eval/ci_low": r["ci_low"], "eval/ci_high": r["ci_high"],
            "eval/policy_version": r["version"]}
