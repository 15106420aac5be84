"""The five simulated tasks, registered with gymnasium on import.

    import gymnasium as gym, rapolicy_ray
    env = gym.make("rapolicy/PlugCharger-v0", config=EnvConfig(image_size=96))

or, without gymnasium's wrappers, ``make_env("plug-charger")``. ``robot.RobotEnv`` is the interface a
real robot implements. Imports core, MuJoCo and gymnasium only.
"""

from __future__ import annotations

import gymnasium as gym

from ..core.choices import unknown
from .config import EnvConfig
from .env import ACTION_DIM, PROPRIO_DIM, ManipulationEnv
from .tasks.banana import PickBanana
from .tasks.five import FiveTask
from .tasks.plug import PlugCharger
from .tasks.stack import StackBlocks
from .tasks.wipe import WipeWhiteboard

TASKS = {cls.name: cls for cls in (PlugCharger, PickBanana, StackBlocks, WipeWhiteboard, FiveTask)}
ENV_IDS = {cls.env_id: cls.name for cls in TASKS.values()}


def resolve_task(name: str) -> str:
    """Task name from a task name or env id; unknown names raise with the closest valid one."""
    if name in TASKS:
        return name
    if name in ENV_IDS:
        return ENV_IDS[name]
    raise unknown("task", name, sorted(TASKS) + sorted(ENV_IDS))


def make_env(task: str, config: EnvConfig | None = None, **config_changes) -> ManipulationEnv:
    """A fresh env of ``task`` (name or env id); keyword arguments override ``config`` fields."""
    cls = TASKS[resolve_task(task)]
    config = (config or EnvConfig()).replace(**config_changes) if config_changes else config
    return ManipulationEnv(cls(), config)


def _entry_point(task: str, config: EnvConfig | None = None, render_mode: str | None = "rgb_array", **changes):
    env = make_env(task, config, **changes)
    env.render_mode = render_mode
    return env


for _cls in TASKS.values():
    if _cls.env_id not in gym.registry:
        gym.register(_cls.env_id, entry_point=_entry_point, kwargs={"task": _cls.name},
                     disable_env_checker=False)

__all__ = ["ACTION_DIM", "PROPRIO_DIM", "TASKS", "EnvConfig", "ManipulationEnv", "make_env", "resolve_task"]
