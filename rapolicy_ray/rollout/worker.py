"""RolloutWorker: owns the env (sim or robot), the operator, the frozen encoder and a copy of the actor.

Per decision: pick up the newest weights if a newer version exists (only
here, between decisions), draw z_t ~ N(0, I), propose a = F(s, z) + eps with
eps ~ N(0, sigma^2 I), execute the chunk while the operator may take over,
and record the transition with z_t, the features, the policy version and the
intervention mask. Each finished episode goes to the sink (the replay).
Plain Python: the Ray wrapper (RolloutActor) lives in the orchestration module.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..envs.chunking import execute_chunk
from ..method.losses import Behaviour
from ..replay.schema import Episode
from .operator_rows import StepLog, operator_rows

#: Returns (version, actor state dict of numpy arrays) when a version newer than the argument exists.
WeightSource = Callable[[int], "tuple[int, dict] | None"]
#: Told the robot seconds of each executed decision; waits while the robot is ahead of the learner
#: (the paced clock, SPEC §8) and returns True once the robot-time budget is spent.
Pace = Callable[[float], bool]


class BudgetSpent(Exception):
    """The robot-time budget ran out inside an episode: the unfinished episode is not recorded."""


@dataclass(frozen=True)
class RolloutConfig:
    """How the rollout side acts. Its sigma, gamma_step and flow_steps are the run's only copy: the learner uses
    them too (``behaviour``, SPEC §4)."""

    #: Std of the exploration noise eps (normalised action units), SPEC §4, and so the likelihood's sigma (eq. 4);
    #: its default and the measurement behind it are Behaviour's (one value).
    sigma: float = Behaviour.sigma
    #: Per-step discount inside a chunk (the chunk return's; the learner's chunk discount is gamma_step ** H).
    gamma_step: float = Behaviour.gamma_step
    #: Euler steps of the actor at rollout and in the learner's losses (None: the actor's own).
    flow_steps: int | None = Behaviour.flow_steps
    #: 0: as fast as the CPU allows; r > 0: each control step lasts control_period / r wall seconds.
    realtime_factor: float = 0.0
    #: Which robot (or sim process) this worker drives; recorded with every transition.
    robot_id: int = 0
    #: Task index recorded with every transition where the env names no prompt (the env's prompt wins: five-task's).
    task_id: int = 0
    #: Also keep a demo row at every this many control steps the operator acted (rollout/operator_rows.py; None:
    #: one row per decision, SPEC §2). Beyond the paper (docs/DEPARTURES.md).
    operator_stride: int | None = None

    def __post_init__(self) -> None:
        if self.sigma < 0 or self.realtime_factor < 0:
            raise ValueError("RolloutConfig.sigma and realtime_factor must be >= 0")
        if self.operator_stride is not None and self.operator_stride < 1:
            raise ValueError(f"RolloutConfig.operator_stride must be a positive number of control steps or None, "
                             f"got {self.operator_stride}")
        self.behaviour  # sigma, gamma_step and flow_steps checked once, where the learner reads them

    @property
    def behaviour(self) -> Behaviour:
        """What the learner must use of how this rollout acts (its likelihood's sigma, discount, Euler steps)."""
        return Behaviour(self.sigma, self.gamma_step, self.flow_steps)


@dataclass
class EpisodeStats:
    """What one episode reports (SPEC §6 inputs)."""

    seed: int
    success: bool
    intervened: bool
    steps: int
    decisions: int
    robot_seconds: float
    wall_seconds: float
    policy_versions: list[int] = field(default_factory=list)
    operator_steps: int = 0
    prompt: int = 0
    #: Why the operator took over, one entry per take-over (SimulatedOperator.reasons).
    takeovers: list[str] = field(default_factory=list)
    #: Risks the operator saw and left alone because the danger was gone when it would have acted.
    let_pass: int = 0

    @property
    def autonomous_success(self) -> bool:
        """Succeeded without any intervention: what rollout/success_rate counts."""
        return self.success and not self.intervened


def takeover_reasons(operator) -> list[str]:
    """The operator's take-over reasons this episode (none for an operator that keeps no reasons)."""
    return list(getattr(operator, "reasons", []))


class RolloutWorker:
    def __init__(self, env, policy, operator, config: RolloutConfig | None = None,
                 weights: WeightSource | None = None, sink: Callable[[Episode], None] | None = None,
                 seed: int = 0, pace: Pace | None = None, recorder=None):
        """``recorder`` (data.record.EpisodeRecorder): every control step of each episode, frames included."""
        self.env, self.policy, self.operator = env, policy, operator
        self.config = config or RolloutConfig()
        self.weights, self.sink, self.pace, self.recorder = weights, sink, pace, recorder
        self.rng = np.random.default_rng(seed)
        self.version = 0
        self.weight_updates = 0

    def maybe_update_weights(self) -> bool:
        """Load the newest published actor if it is newer than ours (call between decisions only)."""
        if self.weights is None:
            return False
        got = self.weights(self.version)
        if got is None:
            return False
        version, state = got
        if version <= self.version:
            return False
        if not all(np.all(np.isfinite(v)) for v in state.values()):
            return False  # a broken publication: keep the last good weights
        self.policy.load_actor_state_dict(state)
        self.version = version
        self.weight_updates += 1
        return True

    def propose(self, features: np.ndarray, proprio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(z_t, a_t) with a_t = clip(F(s, z_t) + eps, -1, 1), both (H, A)."""
        h, a = self.policy.chunk_len, self.policy.action_dim
        z = self.rng.standard_normal((h, a)).astype(np.float32)
        clean = self.policy.sample(features[None], proprio[None], z[None], self.config.flow_steps)[0]
        if not np.all(np.isfinite(clean)):
            raise FloatingPointError(f"the policy (version {self.version}) produced a non-finite action chunk")
        noise = self.rng.normal(0.0, self.config.sigma, clean.shape) if self.config.sigma > 0 else 0.0
        return z, np.clip(clean + noise, -1.0, 1.0).astype(np.float32)

    def run_episode(self, seed: int, options: dict | None = None) -> tuple[Episode, EpisodeStats]:
        cfg = self.config
        t0 = time.perf_counter()
        obs, info = self.env.reset(seed=seed, options=options)
        self.operator.reset(seed)
        period = self.env.config.control_period
        rec = {k: [] for k in ("features", "proprio", "actions", "latents", "chunk_return", "done",
                               "next_features", "next_proprio", "intervened", "policy_version", "step")}
        if self.recorder is not None:
            self.recorder.begin(seed, obs, info)
        log = StepLog([obs]) if cfg.operator_stride else None
        try:
            r, steps = self._decisions(seed, obs, rec, self._on_step(log))
        except BudgetSpent:
            if self.recorder is not None:
                self.recorder.drop()  # as in replay: an episode the budget cut short is not kept
            raise
        if self.recorder is not None:
            self.recorder.end(bool(r.info["success"]))
        arrays = {k: np.asarray(v) for k, v in rec.items()}
        scalars = dict(task_id=int(r.info.get("prompt", cfg.task_id)), robot_id=cfg.robot_id,
                       success=bool(r.info["success"]), length=steps, seed=seed)
        extra = None if log is None else operator_rows(log, self.policy.encode, self.policy.chunk_len,
                                                       cfg.gamma_step, cfg.operator_stride, self.rng)
        if extra is not None:
            for k, v in scalars.items():
                setattr(extra, k, v)
        ep = Episode(**arrays, **scalars, operator_rows=extra)
        stats = EpisodeStats(seed, bool(r.info["success"]), bool(arrays["intervened"].any()), steps,
                             len(arrays["step"]), steps * period, time.perf_counter() - t0,
                             sorted(set(int(v) for v in arrays["policy_version"])),
                             int(arrays["intervened"].sum()), int(r.info.get("prompt", 0)),
                             takeover_reasons(self.operator), int(getattr(self.operator, "let_pass", 0)))
        if self.sink is not None:
            self.sink(ep)
        return ep, stats

    def _on_step(self, log: StepLog | None):
        """``execute_chunk``'s per-step callback: the recorder's and the operator rows' log (None: neither, and
        the sim skips the observations inside a chunk)."""
        calls = [c for c in (None if self.recorder is None else self.recorder.step,
                             None if log is None else log.step) if c is not None]
        if len(calls) < 2:
            return calls[0] if calls else None
        return lambda *a: [c(*a) for c in calls]

    def _decisions(self, seed: int, obs: dict, rec: dict, on_step):
        """The episode's decisions from its first observation, each appended to ``rec``: (last chunk, steps)."""
        cfg = self.config
        period = self.env.config.control_period
        feats = self.policy.encode([obs])[0]
        steps = 0
        while True:
            self.maybe_update_weights()
            z, chunk = self.propose(feats, obs["proprio"])
            step_start = time.perf_counter()
            r = execute_chunk(self.env, chunk, self.operator, cfg.gamma_step, on_step=on_step)
            next_feats = self.policy.encode([r.obs])[0]
            for key, val in (("features", feats), ("proprio", obs["proprio"]), ("actions", r.actions),
                             ("latents", z), ("chunk_return", r.chunk_return), ("done", r.terminated),
                             ("next_features", next_feats), ("next_proprio", r.obs["proprio"]),
                             ("intervened", r.intervened), ("policy_version", self.version), ("step", steps)):
                rec[key].append(val)
            steps += r.n_steps
            if cfg.realtime_factor > 0:
                # Stand in for robot time: a decision lasts as long as its steps would on the robot.
                lag = r.n_steps * period / cfg.realtime_factor - (time.perf_counter() - step_start)
                if lag > 0:
                    time.sleep(lag)
            feats, obs = next_feats, r.obs
            ended = r.terminated or r.truncated
            if self.pace is not None and self.pace(r.n_steps * period) and not ended:
                raise BudgetSpent(f"robot-time budget spent at control step {steps} of the episode (seed {seed})")
            if ended:
                return r, steps
