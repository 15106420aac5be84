"""The learned V(s_t) along rollouts, with and without an operator's disturbance (the paper's value figure).

``rapolicy values --checkpoint RUN_DIR --task TASK [--disturb]``: the newest
``learner.pt`` under the run (or the file given) gives the critic, whose sizes
are read off the checkpoint's tensor shapes; the policy directory gives the
frozen encoder (and, with ``--policy-actor``, the actor). By default the actor
acting in the rollouts is the checkpoint's own, so the values plotted are of
the policy this critic was being trained alongside. The value is the ONLINE
critic's V(s_t) (``Critic.v``), not the EMA target V'.

Rollouts are evaluate.py's: z ~ N(0, I) from the reset seed, no exploration
noise, one decision per action chunk, on the robot a ``Builder`` makes
(``--env MODULE:FACTORY``; default the simulation). A ``Disturbance`` knocks the task's
object away at one decision (opening the fingers first when it is held), as the
paper's person moves the lemon just before the grasp; the same seeds run with
and without it, so the two panels differ only by the disturbance. The
disturbance moves simulated bodies: on a user's robot the figure has the
undisturbed panel only.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..config.builder import Builder, Factories
from ..config.train_config import TrainConfig
from ..envs import ManipulationEnv, resolve_task
from ..envs.chunking import decisions
from ..policy.critic import Critic
from ..policy.policy import Policy, evaluation_latent, expected_chunk_len
from ..workflows.evaluate import EVAL_SEED
from .checkpoints import Loaded, load
from .disturbance import Disturbance, DisturbanceEvent, disturb
from .value_figure import outcome_text, plot_values, write_series

@dataclass
class ValueRollout:
    """One rollout's values: one entry per decision (action chunk)."""

    #: Reset seed (also seeds the latents z).
    seed: int
    #: Prompt index and text.
    prompt: int
    instruction: str
    #: V(s_t) of the online critic at each decision, (T,).
    values: np.ndarray
    #: Control step at each decision, (T,).
    steps: np.ndarray
    #: The frozen encoder's features and the proprio V was computed on, (T, F) and (T, P).
    features: np.ndarray
    proprio: np.ndarray
    success: bool
    #: Why it failed ("" on success or a time-out).
    failure_reason: str
    #: The disturbance asked for (None: an undisturbed rollout).
    disturbance: Disturbance | None = None
    #: What the disturbance did (empty when undisturbed, or the episode ended before it).
    events: list[DisturbanceEvent] = field(default_factory=list)

    @property
    def decisions(self) -> int:
        return len(self.values)

    def record(self) -> dict:
        """The series as JSON-able values (features left out: they are the encoder's, not the figure's)."""
        return {"mode": "disturbed" if self.disturbance is not None else "undisturbed", "seed": self.seed,
                "prompt": self.prompt, "instruction": self.instruction, "success": self.success,
                "failure_reason": self.failure_reason, "decisions": self.decisions,
                "steps": self.steps.tolist(), "values": self.values.tolist(),
                "disturbance": asdict(self.disturbance) if self.disturbance is not None else None,
                "events": [asdict(e) for e in self.events]}


def rollout_values(policy: Policy, critic: Critic, env: ManipulationEnv, seed: int,
                   disturbance: Disturbance | None = None, steps: int | None = None) -> ValueRollout:
    """One episode without exploration noise, V(s_t) before every decision (after a disturbance at it)."""
    rng = np.random.default_rng(seed)  # evaluate.py's latent stream: undisturbed rollouts are its trials
    obs, _ = env.reset(seed=seed)
    values, feats, props, events = [], [], [], []
    stamps = [0]  # the control step each decision starts at: 0, then where the one before it ended

    def decide(obs: dict) -> np.ndarray:
        if disturbance is not None and len(values) == disturbance.at:
            events.append(disturb(env, disturbance, len(values)))
            obs = env.observe()  # V(s_t) and the action see the knocked-away object
        f, p = policy.encode([obs]), obs["proprio"][None]
        with torch.no_grad():
            values.append(float(critic.v(torch.as_tensor(f, dtype=torch.float32), torch.as_tensor(p)).item()))
        feats.append(f[0])
        props.append(p[0])
        return policy.sample(f, p, evaluation_latent(policy, rng)[None], steps)[0]

    for r in decisions(env, obs, decide):
        stamps.append(r.info["step"])
    info = r.info
    return ValueRollout(seed, int(info["prompt"]), env.task.instruction, np.array(values), np.array(stamps[:-1]),
                        np.stack(feats), np.stack(props), bool(info["success"]), info.get("failure_reason", ""),
                        disturbance, events)


def value_rollouts(loaded: Loaded, task: str, n: int, seed: int = EVAL_SEED, disturbance: Disturbance | None = None,
                   max_steps: int | None = None, steps: int | None = None, progress=None,
                   builder: Builder | None = None) -> list[ValueRollout]:
    """``n`` rollouts on reset seeds ``seed``, ``seed + 1``, ...; ``max_steps`` shortens the task's time limit;
    ``builder`` makes the robot (default: the simulation's)."""
    if n <= 0:
        raise ValueError(f"--rollouts must be positive, got {n}")
    policy = loaded.policy
    builder = builder or Builder(TrainConfig())
    env = builder.env(task, policy, max_steps=max_steps)
    try:
        if disturbance is not None and not isinstance(env, ManipulationEnv):
            raise ValueError(f"--disturb knocks the object away in the simulation; the robot of "
                             f"{builder.cfg.factories.env} is {type(env).__name__}: drop --disturb")
        if expected_chunk_len(policy, env.task.chunk_len) != policy.chunk_len:
            raise ValueError(f"policy {loaded.policy_dir} makes chunks of {policy.chunk_len} steps, task {task!r} "
                             f"uses H = {env.task.chunk_len}; pass --policy trained on {task!r}")
        out = []
        for i in range(n):
            out.append(rollout_values(policy, loaded.critic, env, seed + i, disturbance, steps))
            if progress is not None:
                progress(out[-1])
        return out
    finally:
        env.close()


def _summary(r: ValueRollout) -> str:
    return (f"  seed {r.seed}{' disturbed' if r.disturbance else ''}: {outcome_text(r)}, {r.decisions} decisions, "
            f"V {r.values[0]:.2f} -> {r.values[-1]:.2f}")


@dataclass
class ValuesResult:
    """What ``run_values`` made."""

    figure: Path
    series_json: Path
    series_csv: Path
    undisturbed: list[ValueRollout]
    disturbed: list[ValueRollout]
    loaded: Loaded


def run_values(checkpoint, task: str, *, policy_dir=None, rollouts: int = 4, disturbance: Disturbance | None = None,
               out=None, seed: int | None = None, policy_actor: bool = False, max_steps: int | None = None,
               flow_steps: int | None = None, env: str = Factories.env, policy_class: str = Factories.policy,
               log=print) -> ValuesResult:
    """Load, roll out (and again, disturbed, on the same seeds), plot, write the series; see the module doc.

    ``seed`` None: the evaluation seeds, so the undisturbed rollouts are ``rapolicy eval``'s first trials.
    ``flow_steps`` None: the actor's own (a flow-steps-k run rolls out with k: pass it).
    ``env``, ``policy_class``: ``MODULE:NAME`` of the robot and of the policy's class (default the simulation and
    the framework's ``Policy``), made by the ``Builder`` as in training.
    """
    task = resolve_task(task)
    seed = EVAL_SEED if seed is None else seed
    if rollouts <= 0:  # before loading anything
        raise ValueError(f"--rollouts must be positive, got {rollouts}")
    log = log or (lambda _: None)
    builder = Builder(TrainConfig(factories=Factories(env=env, policy=policy_class).check()))
    loaded = load(checkpoint, task, policy_dir, policy_actor, builder.policy)
    log(f"critic {loaded.checkpoint} (groups {loaded.counters.get('groups', '?')}); policy {loaded.policy_dir}"
        f"{' (its own actor)' if policy_actor else ' (actor from the checkpoint)'}")
    # Disturbed first: a robot that cannot be disturbed is refused before any rollout.
    knocked = value_rollouts(loaded, task, rollouts, seed, disturbance, max_steps, flow_steps,
                             lambda r: log(_summary(r)), builder) if disturbance else []
    plain = value_rollouts(loaded, task, rollouts, seed, None, max_steps, flow_steps, lambda r: log(_summary(r)),
                           builder)
    base = loaded.run_dir if loaded.run_dir is not None else Path(".")
    out_dir = Path(out) if out is not None else base / "values"
    out_dir.mkdir(parents=True, exist_ok=True)
    c = loaded.counters
    title = f"{task}: learned V(s_t), critic at group {c.get('groups', '?')} ({c.get('critic_steps', '?')} critic steps)"
    fig = plot_values(plain, knocked, out_dir / "values.png", title)
    meta = {"task": task, "checkpoint": str(loaded.checkpoint), "policy": str(loaded.policy_dir),
            "actor": "policy" if policy_actor else "checkpoint", "value": "online critic V(s_t), not the EMA target",
            "counters": loaded.counters, "seed": seed}
    js, cs = write_series(plain + knocked, out_dir, meta)
    return ValuesResult(fig, js, cs, plain, knocked, loaded)
