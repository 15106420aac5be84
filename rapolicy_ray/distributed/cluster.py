"""Joining a cluster (``RAY_ADDRESS``) or starting a local Ray: one call, before anything remote is made."""

from __future__ import annotations

import logging
import os
import time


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
        # Ray's own start line off: a run refused right after (check_resources) says one line, not two.
        ray.init(address="local", num_cpus=num_cpus, namespace=namespace, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.WARNING)


#: Seconds a run on a cluster (RAY_ADDRESS) waits for nodes to offer what it asks (an autoscaler adding them).
RESOURCE_WAIT_S = float(os.environ.get("RAPOLICY_RESOURCE_WAIT_S", "120"))


def needed_resources(cfg) -> dict[str, float]:
    """What the run's learner workers, rollout actors and a placed replay ask Ray for, together (the other actors
    ask for none)."""
    need: dict[str, float] = {}
    per_worker = {**cfg.learner_placement.per_worker(), **({"GPU": 1.0} if cfg.use_gpu else {})}
    per_rollout = cfg.rollout_placement.per_worker()
    per_replay = cfg.replay_placement.per_worker() if cfg.replay_placement is not None else {}
    for per, n in ((per_worker, cfg.learner_workers), (per_rollout, cfg.rollout_actors), (per_replay, 1)):
        for k, v in per.items():
            if v:
                need[k] = need.get(k, 0.0) + v * n
    return need


def check_resources(cfg, log=print) -> None:
    """Refuse, in one line, a run the cluster cannot place (it would wait for ever at "groups 0"); on a cluster,
    first wait up to RESOURCE_WAIT_S for nodes to join. Every rollout actor (a robot) also needs a CPU of its own
    somewhere: a run of more robots than the cluster has CPUs is refused."""
    import ray

    def short() -> list[str]:
        have = ray.cluster_resources()
        need = needed_resources(cfg)
        need["CPU"] = max(need.get("CPU", 0.0), float(cfg.rollout_actors))
        return [f"{v:g} {k} (has {have.get(k, 0):g})" for k, v in sorted(need.items()) if v > have.get(k, 0) + 1e-9]

    missing, deadline = short(), time.time() + (RESOURCE_WAIT_S if os.environ.get("RAY_ADDRESS") else 0)
    if missing and time.time() < deadline:
        log(f"waiting up to {RESOURCE_WAIT_S:g} s for the cluster to offer {', '.join(missing)}")
    while missing and time.time() < deadline:
        time.sleep(2.0)
        missing = short()
    if missing:
        raise ValueError(f"the Ray cluster cannot place this run: it needs {', '.join(missing)} for "
                         f"{cfg.learner_workers} learner workers and {cfg.rollout_actors} rollout actors; ask for "
                         "fewer (--learner-workers, --rollout-actors) or add nodes that offer them")
