"""Where Ray puts a process of the run: the resources a rollout actor or a learner worker asks for.

On one machine the defaults keep everything placeable (rollout asks for no
CPU, RESEARCH.md: ``num_cpus=0`` actors run beside the train workers). On a
cluster a custom resource that only the CPU (simulation) nodes advertise,
e.g. ``Placement(num_cpus=1, resources={"sim": 1})`` with ``ray start
--resources='{"sim": 4}'`` there, keeps rollout off the head and the GPU
nodes, and lets the autoscaler add CPU nodes for more robots.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

#: Resource names that have their own field (Ray refuses them inside ``resources``).
BUILTIN = ("CPU", "GPU", "memory", "object_store_memory")


@dataclass(frozen=True)
class Placement:
    """The Ray resources one process asks for."""

    #: Logical CPUs (0: placed without regard to CPUs, on any node).
    num_cpus: float = 0.0
    #: Logical GPUs (for the learner, ``use_gpu`` already asks for 1 per worker).
    num_gpus: float = 0.0
    #: Custom resources by name, e.g. {"sim": 1} for a resource only the simulation nodes advertise.
    resources: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name, v in (("num_cpus", self.num_cpus), ("num_gpus", self.num_gpus), *self.resources.items()):
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"placement resource {name!r} must be a finite number >= 0, got {v!r}")
        clash = [k for k in self.resources if k in BUILTIN or not isinstance(k, str) or not k]
        if clash:
            raise ValueError(f"placement resources {clash} are not custom resource names: "
                             "give CPUs and GPUs as num_cpus / num_gpus")

    def actor_options(self) -> dict:
        """Keyword arguments of ``ActorClass.options`` for this placement."""
        return {"num_cpus": self.num_cpus, "num_gpus": self.num_gpus, "resources": dict(self.resources)}

    def per_worker(self) -> dict[str, float]:
        """``ScalingConfig.resources_per_worker`` (zero entries left out: Ray would drop them anyway)."""
        out = {"CPU": self.num_cpus, "GPU": self.num_gpus, **self.resources}
        return {k: float(v) for k, v in out.items() if v}


def parse_resources(text: str, flag: str = "--rollout-resources") -> dict[str, float]:
    """Custom resources from the command line: a JSON object ('{"sim": 1}') or ``name=amount[,name=amount]``.

    The second form has no quotes or braces, so it fits a KubeRay RayJob entrypoint (which forbids quotes).
    """
    text = text.strip()
    if not text.startswith("{"):
        return _pairs(text, flag)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{flag} {text!r} is not JSON ({e.msg}); expected e.g. '{{\"sim\": 1}}' or sim=1") from None
    if not isinstance(data, dict):  # a ValueError: the CLI reports those as one line
        raise ValueError(  # noqa: TRY004
            f"{flag} {text!r}: expected a JSON object of resource names to amounts, e.g. '{{\"sim\": 1}}'")
    return data


def _pairs(text: str, flag: str) -> dict[str, float]:
    out = {}
    for item in filter(None, (p.strip() for p in text.split(","))):
        name, sep, amount = (part.strip() for part in item.partition("="))
        try:
            value = float(amount)
        except ValueError:
            value = None
        if not (sep and name) or value is None:
            raise ValueError(f"{flag} {text!r}: expected name=amount[,name=amount] (e.g. sim=1) "
                             "or a JSON object (e.g. '{\"sim\": 1}')")
        out[name] = value
    if not out:
        raise ValueError(f"{flag} is empty; expected e.g. sim=1")
    return out
