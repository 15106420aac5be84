"""Joining or starting Ray, and running a queue of Ray tasks (a sweep's cells)."""

from __future__ import annotations

import os


def run_queue(fn, items, concurrent: int, submit, done) -> None:
    """Run ``fn`` as a Ray task per item, at most ``concurrent`` at once, in the items' order (a sweep's cells).

    ``submit(item, running, queued)`` returns ``(args, options)`` for the task
    (``options`` as ``.options(...)``: num_cpus, name) or None when it handled
    the item itself; ``done(item, result)`` gets the task's return value, or
    the exception when the task itself died (worker lost, out of memory).
    ``ray.remote`` stays in this layer: the caller knows no Ray.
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


def init_ray(num_cpus: int | None = None, namespace: str = "rapolicy") -> None:
    """Join ``RAY_ADDRESS`` when set (a cluster, or inside ``ray job submit``), else start a local Ray."""
    import ray

    if ray.is_initialized():
        return
    os.environ.setdefault("RAY_TRAIN_ENABLE_PRINT_PATCH", "0")
    address = os.environ.get("RAY_ADDRESS")
    if address:
        from .ray_address import probe

        probe(address)  # a dead address fails in seconds with the fix, not after minutes of retries
        ray.init(address=address, namespace=namespace, log_to_driver=False)
    else:
        ray.init(address="local", num_cpus=num_cpus, namespace=namespace, include_dashboard=False, log_to_driver=False)
