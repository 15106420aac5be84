"""Pictures of the tasks: a PNG of both cameras per task and a GIF of one expert episode."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from ..envs import TASKS, EnvConfig, make_env, resolve_task
from ..envs.chunking import closed_loop, play_episode
from ..experts import make_expert


def save_png(frame: np.ndarray, path) -> Path:
    Image.fromarray(frame).save(path)
    return Path(path)


def save_gif(frames: list[np.ndarray], path, fps: float = 10.0) -> Path:
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return Path(path)


def expert_episode_frames(task: str, seed: int, size: int) -> tuple[list[np.ndarray], bool]:
    env = make_env(task, EnvConfig(image_size=size))
    try:
        expert = make_expert(env, seed=seed)
        obs, _ = env.reset(seed=seed)
        expert.reset(seed=seed)
        frames = [env.render().copy()]
        r = play_episode(env, obs, closed_loop(expert.act),
                         on_step=lambda *_: frames.append(env.render().copy()))  # a frame after every step
        return frames, bool(r.info["success"])
    finally:
        env.close()


def render_tasks(task: str, out, *, size: int = 256, seed: int = 0, gif: bool = True, gif_size: int = 128) -> list[Path]:
    """Write ``<task>.png`` (scene | wrist) for each task (``task`` = "all" or a name), and GIFs."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names = list(TASKS) if task == "all" else [resolve_task(task)]
    written = []
    for name in names:
        env = make_env(name, EnvConfig(image_size=size))
        try:
            env.reset(seed=seed)
            written.append(save_png(env.render(), out / f"{name}.png"))
        finally:
            env.close()
        if gif:
            frames, _ = expert_episode_frames(name, seed, gif_size)
            written.append(save_gif(frames, out / f"{name}_expert.gif"))
    return written
