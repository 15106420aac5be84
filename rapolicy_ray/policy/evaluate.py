"""Evaluation of a policy: seeded trials, no exploration noise, one-step sampling."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..envs import EnvConfig, make_env
from ..envs.chunking import execute_chunk
from ..progress import bar as progress_bar
from ..stats import rate_text
from .policy import Policy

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


def evaluate(policy: Policy, task: str, trials: int, *, seed: int = EVAL_SEED, steps: int | None = None,
             progress: bool = True) -> EvalResult:
    """``trials`` episodes per prompt; z ~ N(0, I) from the trial's seed, no exploration noise."""
    if trials <= 0:
        raise ValueError(f"--trials must be positive, got {trials}")
    state = policy.config.encoder.kind == "state"
    env = make_env(task, EnvConfig(render=not state, image_size=policy.config.encoder.image_size))
    if env.task.chunk_len != policy.chunk_len:
        raise ValueError(f"policy makes chunks of {policy.chunk_len} steps, task {task!r} uses H = "
                         f"{env.task.chunk_len}; use a checkpoint trained on {task!r}")
    result = EvalResult(env.task.name)
    bar = progress_bar(total=trials * len(env.task.prompts), desc=f"eval {env.task.name}", unit="ep", enabled=progress)
    try:
        for p, prompt in enumerate(env.task.prompts):
            wins = 0
            for i in range(trials):
                s = seed + 1000 * p + i
                rng = np.random.default_rng(s)
                obs, _ = env.reset(seed=s, options={"prompt": p})
                while True:
                    z = rng.standard_normal((policy.chunk_len, policy.action_dim)).astype(np.float32)
                    r = execute_chunk(env, np.clip(policy.act(obs, z, steps), -1, 1))
                    obs = r.obs
                    if r.terminated or r.truncated:
                        break
                wins += bool(r.info["success"])
                result.episode_lengths.append(r.info["step"])
                bar.update(1)
            result.rows.append((prompt, wins, trials))
            bar.set_postfix(success=f"{result.successes}/{len(result.episode_lengths)}")
    finally:
        bar.close()
        env.close()
    return result
