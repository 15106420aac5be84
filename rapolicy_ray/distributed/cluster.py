"""Joining a cluster (``RAY_ADDRESS``) or starting a local Ray: one call, before anything remote is made."""

from __future__ import annotations

import os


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
