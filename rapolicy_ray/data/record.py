"""Record scripted-expert demonstrations into a demo directory, and whole online episodes as rollout runs them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.progress import bar as progress_bar
from ..envs import EnvConfig, make_env
from ..envs.chunking import closed_loop, play_episode
from ..experts import make_expert
from .demos import DemoWriter, EpisodeBuffer


@dataclass(frozen=True)
class RecordSummary:
    task: str
    episodes: int
    attempts: int
    out: str


def record_demos(task: str, n: int, seed: int, out, *, noise: float = 0.0, clean_labels: bool = False,
                 image_size: int | None = 96, max_attempts: int | None = None,
                 progress: bool = True) -> RecordSummary:
    """Record ``n`` successful expert episodes per prompt of ``task``.

    Episode k is reset with seed ``seed + k``; failed attempts (possible with
    ``noise`` > 0) are skipped and counted. ``image_size`` None records no frames.
    ``clean_labels``: the noisy action is executed and the expert's own (``Expert.last_clean``) recorded (DART).
    """
    if n <= 0:
        raise ValueError(f"--n must be a positive number of episodes, got {n}")
    if clean_labels and noise <= 0:
        raise ValueError("clean labels need expert noise to differ from the executed actions: pass --noise > 0")
    config = EnvConfig(image_size=96, render=False) if image_size is None else EnvConfig(image_size=image_size)
    env = make_env(task, config)
    expert = make_expert(env, noise=noise, seed=seed)
    prompts = len(env.task.prompts)
    target = n * prompts
    max_attempts = max_attempts or 3 * target + 10
    writer = DemoWriter(out, env.task.name, env.task.state_dim, image_size, meta={
        "noise": noise, "clean_labels": clean_labels, "first_seed": seed, "control_hz": config.control_hz,
        "pos_limit": config.pos_limit, "yaw_limit": config.yaw_limit, "chunk_len": env.task.chunk_len, "prompts": list(env.task.prompts)})
    recorder = EpisodeRecorder(out, env.task.name, env.task.state_dim, writer=writer)
    # DART: the noisy action is executed, the expert's own recorded in its place.
    on_step = (lambda _, *rest: recorder.step(expert.last_clean, *rest)) if clean_labels else recorder.step
    attempts = 0
    bar = progress_bar(total=target, desc=f"demos {env.task.name}", unit="ep", enabled=progress)
    try:
        while writer.count < target:
            if attempts >= max_attempts:
                raise RuntimeError(f"only {writer.count}/{target} successful episodes in {attempts} attempts; "
                                   f"lower the expert noise (now {noise})")
            ep_seed = seed + attempts
            obs, info = env.reset(seed=ep_seed, options={"prompt": writer.count % prompts})
            expert.reset(seed=ep_seed)
            recorder.begin(ep_seed, obs, info)
            r = play_episode(env, obs, closed_loop(expert.act), on_step=on_step)
            attempts += 1
            if r.info["success"]:
                recorder.end(True)
                bar.update(1)
            else:
                recorder.drop()  # a failed attempt is counted, not kept
            bar.set_postfix(attempts=attempts)
    finally:
        bar.close()
        env.close()
    return RecordSummary(env.task.name, writer.count, attempts, str(out))



def record_policy_episodes(task: str, policy, n: int, seed: int, out, *, operator_config=None,
                           progress: bool = True) -> RecordSummary:
    """``n`` episodes per prompt acted by ``policy`` (``act(obs, z)``: a served one, or any VLAPolicy), each kept
    whole whatever its outcome; with ``operator_config`` the simulated operator may take over and its steps
    are marked (DAgger-style recording). Episode k resets with seed ``seed + k``."""
    from ..experts.operator import SimulatedOperator

    if n <= 0:
        raise ValueError(f"--n must be a positive number of episodes, got {n}")
    size = getattr(policy, "camera_size", None)
    env = make_env(task, EnvConfig(image_size=96, render=False) if size is None else EnvConfig(image_size=size))
    operator = SimulatedOperator(env, operator_config, seed=seed) if operator_config is not None else None
    recorder = EpisodeRecorder(out, env.task.name, env.task.state_dim, {
        "first_seed": seed, "control_hz": env.config.control_hz, "pos_limit": env.config.pos_limit,
        "yaw_limit": env.config.yaw_limit, "chunk_len": env.task.chunk_len, "prompts": list(env.task.prompts),
        "recorded_by": type(policy).__name__, "operator": operator_config is not None})
    total = n * len(env.task.prompts)
    rng = np.random.default_rng(seed)
    bar = progress_bar(total=total, desc=f"record {env.task.name}", unit="ep", enabled=progress)
    wins = 0
    try:
        for k in range(total):
            obs, info = env.reset(seed=seed + k, options={"prompt": k % len(env.task.prompts)})
            if operator is not None:
                operator.reset(seed + k)
            recorder.begin(seed + k, obs, info)
            r = play_episode(env, obs, lambda o: policy.act(
                o, rng.standard_normal((policy.chunk_len, policy.action_dim)).astype(np.float32)), operator,
                on_step=recorder.step)
            recorder.end(bool(r.info["success"]))
            wins += bool(r.info["success"])
            bar.update(1)
            bar.set_postfix(success=f"{wins}/{k + 1}")
    finally:
        bar.close()
        env.close()
    return RecordSummary(env.task.name, total, total, str(out))


class EpisodeRecorder:
    """Every control step of the episodes a rollout runs (frames if the robot renders them, the executed
    action, the operator's mask, reward and endings, success) into a demo directory, one file per episode,
    so that what online learning collected exports as demos do (``rapolicy demos export``).

    The rollout calls ``begin`` after a reset, ``step`` after each control step (``execute_chunk``'s
    ``on_step``), then ``end`` or ``drop`` (an episode the budget cut short is not kept, as in replay)."""

    def __init__(self, out, task: str, state_dim: int, meta: dict | None = None, writer: DemoWriter | None = None):
        """``writer``: one made up front (``record_demos``: a fresh directory, the image size its own); None: one
        appending to ``out``, made at the first observation."""
        self.out, self.task, self.state_dim, self.meta = out, task, state_dim, dict(meta or {})
        self.writer = writer
        self.episode: EpisodeBuffer | None = None

    def begin(self, seed: int, obs: dict, info: dict) -> None:
        if self.writer is None:  # the image size is the robot's: known at the first observation
            size = obs["wrist_rgb"].shape[0] if "wrist_rgb" in obs else None
            self.writer = DemoWriter(self.out, self.task, self.state_dim, size, self.meta, append=True)
        self.episode = EpisodeBuffer(seed, int(info.get("prompt", 0)), obs["instruction"])
        self.last = (obs, info)

    def step(self, action, reward: float, terminated: bool, truncated: bool, intervened: bool, obs: dict,
             info: dict) -> None:
        before, info_before = self.last
        if "privileged" not in info_before:  # a robot without the simulator's privileged state
            info_before = {**info_before, "privileged": np.zeros(self.state_dim, np.float32)}
        self.episode.add(before, info_before, action, reward, terminated, truncated, intervened)
        self.last = (obs, info)

    def end(self, success: bool) -> None:
        self.writer.write(self.episode, success)
        self.episode = None

    def drop(self) -> None:
        self.episode = None

