"""Scripted experts (one per task) and the simulated operator built on them.

Imports envs (and the privileged state they expose); nothing above."""

from __future__ import annotations


def make_expert(env, noise: float = 0.0, seed: int | None = None):
    """The scripted expert of ``env``'s task."""
    from .banana import BananaExpert
    from .five import FiveTaskExpert
    from .plug import PlugExpert
    from .stack import StackExpert
    from .wipe import WipeExpert

    experts = {"plug-charger": PlugExpert, "pick-banana": BananaExpert, "stack-blocks": StackExpert,
               "wipe-whiteboard": WipeExpert, "five-task": FiveTaskExpert}
    try:
        cls = experts[env.task.name]
    except KeyError:
        raise ValueError(f"no scripted expert for task {env.task.name!r}; known: {sorted(experts)}") from None
    return cls(env, noise=noise, seed=seed)
