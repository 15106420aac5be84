"""The Ray wrappers of the plain services: the only module that uses ``ray.remote``.

The services (``services.py``, ``rollout_service.py``, ``periodic_eval.py``)
are plain classes that run and test without Ray; here they become actors, and
a sweep's cells become Ray tasks (``run_queue``), so no caller knows Ray.
"""

from __future__ import annotations

from ..config.builder import Builder
from . import services
from .cluster import init_ray
from .periodic_eval import Evaluator, PeriodicEvaluation
from .rollout_service import RolloutService
from .where import on_driver_node

WeightStoreActor = None
ReplayActor = None
CoordinatorActor = None
RolloutActor = None


class Located:
    """What every actor of a run answers besides its service's calls: the node Ray runs it on (where.py)."""

    def node_id(self) -> str:
        import ray

        return ray.get_runtime_context().get_node_id()


def _actor(cls, **options):
    """``cls`` as a Ray actor class that also answers ``node_id`` (its name kept: Ray's state API shows it)."""
    import ray

    return ray.remote(**options)(type(cls.__name__, (cls, Located), {"__module__": cls.__module__}))


def ray_actors():
    """The Ray wrappers of the plain services (made on first use, after ``ray`` is imported)."""
    global WeightStoreActor, ReplayActor, CoordinatorActor, RolloutActor
    if WeightStoreActor is None:
        WeightStoreActor = _actor(services.WeightStore, num_cpus=0)
        ReplayActor = _actor(services.ReplayService, num_cpus=0)
        CoordinatorActor = _actor(services.Coordinator, num_cpus=0)
        # Two threads: one runs the episode loop, the other answers stop/version calls.
        RolloutActor = _actor(RolloutService, num_cpus=0, max_concurrency=2)
    return WeightStoreActor, ReplayActor, CoordinatorActor, RolloutActor


def start_periodic_eval(builder: Builder, policy_dir, store, run_log, log, robot_s0: float):
    """The evaluation actor and its driver-side poller, or None when the config turns it off."""
    import ray

    cfg = builder.cfg
    pe = cfg.periodic_eval
    if pe.every_robot_minutes is None or cfg.mode != "concurrent":
        return None
    # Beside the services on the driver's node: placed anywhere, it would die with a robot's or learner's node.
    actor = ray.remote(num_cpus=0, **on_driver_node())(Evaluator).remote(builder, str(policy_dir), cfg.task,
                                                                         pe.trials, cfg.rollout.flow_steps)
    return PeriodicEvaluation(pe, actor, store, run_log, log, robot_s0, paced=cfg.robot_seconds_per_group is not None)


def run_queue(fn, items, concurrent: int, submit, done) -> None:
    """Run ``fn`` as a Ray task per item, at most ``concurrent`` at once, in the items' order (a sweep's cells).

    ``submit(item, running, queued)`` returns ``(args, options)`` for the task
    (``options`` as ``.options(...)``: num_cpus, name) or None when it handled
    the item itself; ``done(item, result)`` gets the task's return value, or
    the exception when the task itself died (worker lost, out of memory).
    ``ray.remote`` stays in this module: the caller knows no Ray.
    """
    import ray

    init_ray()
    task = ray.remote(max_retries=0)(fn)
    queue, pending = list(items), {}
    while queue or pending:
        while queue and len(pending) < concurrent:
            item = queue.pop(0)
            call = submit(item, len(pending) + 1, len(queue))
            if call is not None:
                args, options = call
                pending[task.options(**options).remote(*args)] = item
        if not pending:
            continue
        ready, _ = ray.wait(list(pending), num_returns=1)
        item = pending.pop(ready[0])
        try:
            result = ray.get(ready[0])
        except Exception as e:  # noqa: BLE001 - handed to the caller, which records it
            result = e
        done(item, result)
