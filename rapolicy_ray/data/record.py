"""Record scripted-expert demonstrations into a demo directory."""

from __future__ import annotations

from dataclasses import dataclass

from ..core.progress import bar as progress_bar
from ..envs import EnvConfig, make_env
from ..experts import make_expert
from .demos import DemoWriter, EpisodeBuffer


@dataclass(frozen=True)
class RecordSummary:
    task: str
    episodes: int
    attempts: int
    out: str


def record_demos(task: str, n: int, seed: int, out, *, noise: float = 0.0, image_size: int | None = 96,
                 max_attempts: int | None = None, progress: bool = True) -> RecordSummary:
    """Record ``n`` successful expert episodes per prompt of ``task``.

    Episode k is reset with seed ``seed + k``; failed attempts (possible with
    ``noise`` > 0) are skipped and counted. ``image_size`` None records no frames.
    """
    if n <= 0:
        raise ValueError(f"--n must be a positive number of episodes, got {n}")
    config = EnvConfig(image_size=96, render=False) if image_size is None else EnvConfig(image_size=image_size)
    env = make_env(task, config)
    expert = make_expert(env, noise=noise, seed=seed)
    prompts = len(env.task.prompts)
    target = n * prompts
    max_attempts = max_attempts or 3 * target + 10
    writer = DemoWriter(out, env.task.name, env.task.state_dim, image_size, meta={
        "noise": noise, "first_seed": seed, "control_hz": config.control_hz, "pos_limit": config.pos_limit,
        "yaw_limit": config.yaw_limit, "chunk_len": env.task.chunk_len, "prompts": list(env.task.prompts)})
    attempts = 0
    bar = progress_bar(total=target, desc=f"demos {env.task.name}", unit="ep", enabled=progress)
    try:
        while writer.count < target:
            if attempts >= max_attempts:
                raise RuntimeError(f"only {writer.count}/{target} successful episodes in {attempts} attempts; "
                                   f"lower the expert noise (now {noise})")
            ep_seed = seed + attempts
            prompt = writer.count % prompts
            obs, info = env.reset(seed=ep_seed, options={"prompt": prompt})
            expert.reset(seed=ep_seed)
            ep = EpisodeBuffer(ep_seed, prompt, env.task.instruction)
            while True:
                action = expert.act()
                nxt, reward, term, trunc, nxt_info = env.step(action)
                ep.add(obs, info, action, reward, term, trunc)
                obs, info = nxt, nxt_info
                if term or trunc:
                    break
            attempts += 1
            if info["success"]:
                writer.write(ep, success=True)
                bar.update(1)
            bar.set_postfix(attempts=attempts)
    finally:
        bar.close()
        env.close()
    return RecordSummary(env.task.name, writer.count, attempts, str(out))
