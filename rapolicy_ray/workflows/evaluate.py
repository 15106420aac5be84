"""Evaluation of a policy: seeded trials, no exploration noise, one-step sampling."""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
import torch

from ..core.progress import bar as progress_bar
from ..core.stats import rate_text
from ..envs import EnvConfig
from ..envs import make_env as make_sim
from ..envs.chunking import play_episode
from ..policy.policy import VLAPolicy, evaluation_latent, expected_chunk_len

#: Evaluation reset seeds start here: apart from demo (0..) and corpus (100000..) seeds.
EVAL_SEED = 1_000_000


@dataclass
class EvalResult:
    task: str
    #: (prompt text, successes, trials) per prompt.
    rows: list[tuple[str, int, int]] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)

    @property
    def successes(self) -> int:
        return sum(r[1] for r in self.rows)

    @property
    def trials(self) -> int:
        return sum(r[2] for r in self.rows)

    @property
    def success_rate(self) -> float:
        return self.successes / max(1, self.trials)

    def table(self) -> str:
        lines = ["| task | instruction | success |", "| --- | --- | --- |"]
        for prompt, s, n in self.rows:
            lines.append(f"| {self.task} | {prompt} | {rate_text(s, n)} |")
        if len(self.rows) > 1:
            lines.append(f"| {self.task} | all | {rate_text(self.successes, self.trials)} |")
        return "\n".join(lines)


def env_config(policy: VLAPolicy | None) -> EnvConfig:
    """The robot's config for ``policy``: cameras rendered at its ``camera_size``, none for a state policy."""
    size = policy.camera_size if policy is not None else None
    return EnvConfig(render=size is not None, **({"image_size": size} if size is not None else {}))


@contextmanager
def one_thread():
    """torch on one CPU thread for the block, then as it was. A camera policy's CNN sums in another order on two
    threads than on one; contact turns that last bit into another episode, so the same vision policy scored 0/20
    on one thread and 1/20 on two (the notebook section 22.2). On one thread an evaluation is the same in any
    process: a run's own, ``rapolicy eval``'s, a benchmark's."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


def sim_env(task: str, policy: VLAPolicy):
    """The simulated task, as ``policy`` reads it."""
    return make_sim(task, env_config(policy))


def evaluate(policy: VLAPolicy, task: str, trials: int, *, seed: int = EVAL_SEED, steps: int | None = None,
             progress: bool = True, make_env=None) -> EvalResult:
    """``trials`` episodes per prompt; z ~ N(0, I) from the trial's seed, no exploration noise.

    ``make_env(task, policy) -> RobotEnv``: the robot (a run's ``Builder.env``); None: the simulation.
    """
    if trials <= 0:
        raise ValueError(f"--trials must be positive, got {trials}")
    env = (make_env or sim_env)(task, policy)
    if expected_chunk_len(policy, env.task.chunk_len) != policy.chunk_len:
        raise ValueError(f"policy makes chunks of {policy.chunk_len} steps, task {task!r} uses H = "
                         f"{env.task.chunk_len}; use a checkpoint trained on {task!r}")
    result = EvalResult(env.task.name)
    bar = progress_bar(total=trials * len(env.task.prompts), desc=f"eval {env.task.name}", unit="ep", enabled=progress)
    try:
        with one_thread():
            for p, prompt in enumerate(env.task.prompts):
                wins = 0
                for i in range(trials):
                    s = seed + 1000 * p + i
                    rng = np.random.default_rng(s)
                    obs, _ = env.reset(seed=s, options={"prompt": p})
                    r = play_episode(env, obs, lambda o: policy.act(o, evaluation_latent(policy, rng), steps))
                    wins += bool(r.info["success"])
                    result.episode_lengths.append(r.info["step"])
                    bar.update(1)
                result.rows.append((prompt, wins, trials))
                bar.set_postfix(success=f"{result.successes}/{len(result.episode_lengths)}")
    finally:
        bar.close()
        env.close()
    return result


@dataclass(frozen=True)
class PeriodicEval:
    """When and how much to evaluate during training (the final evaluation always runs)."""

    #: Robot minutes between evaluations; None: none during training (a real robot without a simulator of it).
    every_robot_minutes: float | None = 2.0
    #: Trials per evaluation per prompt, from the project's evaluation seeds (the final evaluation's first ones).
    trials: int = 20

    def __post_init__(self) -> None:
        if self.every_robot_minutes is not None and self.every_robot_minutes <= 0:
            raise ValueError(f"periodic_eval.every_robot_minutes must be > 0 (or none: off), "
                             f"got {self.every_robot_minutes}")
        if self.trials < 1:
            raise ValueError(f"periodic_eval.trials must be >= 1, got {self.trials}")
