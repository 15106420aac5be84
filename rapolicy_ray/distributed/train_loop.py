"""``train_loop_per_worker`` for ``ray.train.torch.TorchTrainer``: update groups until told to stop.

Per group: rank 0 freezes the replay's sampling set (``begin_group``), every
rank samples its share of the batch (112 split across workers), runs 20 critic
+ 5 actor updates with averaged gradients, and rank 0 publishes the actor
(``weights.Publisher``: one put, the WeightStore handed the reference; the
last version by value when the loop ends) and pushes metrics to the
Coordinator. Every
``checkpoint_every`` groups all ranks call ``ray.train.report`` (a barrier);
rank 0 attaches the checkpoint (models, optimisers, group counter).

On a GPU worker (``use_gpu``) the learner, its batches and the flags every
rank shares live on ``ray.train.torch.get_device()`` (NCCL takes CUDA tensors
only); on CPU that device is the CPU and nothing moves. Each rank reports its
start (pid, and the group it restored from) to the Coordinator: a restarted
worker group is visible in the driver's log and in the run's counters.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from pathlib import Path

import torch

from ..learner.learner import Learner
from ..learner.reset import RESET_BATCH, chunk_sizes, retrain_actor
from .weights import Publisher

CHECKPOINT_FILE = "learner.pt"


def _broadcast_flag(flag: bool, world: int, device: torch.device) -> bool:
    if world == 1:
        return flag
    import torch.distributed as dist

    t = torch.tensor([int(flag)], device=device)
    dist.broadcast(t, 0)
    return bool(t.item())


def _barrier(world: int) -> None:
    if world > 1:
        import torch.distributed as dist

        dist.barrier()


def _report(learner: Learner, metrics: dict, rank: int, with_checkpoint: bool, run_id: str | None = None) -> None:
    import ray.train

    if not with_checkpoint:
        ray.train.report(metrics)
        return
    with tempfile.TemporaryDirectory() as d:
        ckpt = None
        if rank == 0:
            # The MLflow run id travels with the checkpoint: a restore continues the same run.
            torch.save({**learner.state_dict(), "mlflow_run_id": run_id}, Path(d) / CHECKPOINT_FILE)
            ckpt = ray.train.Checkpoint.from_directory(d)
        ray.train.report(metrics, checkpoint=ckpt)


def _restore(learner: Learner) -> bool:
    import ray.train

    ckpt = ray.train.get_checkpoint()
    if ckpt is None:
        return False
    with ckpt.as_directory() as d:
        # Through the CPU: the checkpoint may come from a GPU worker; load_state_dict moves it to our device.
        learner.load_state_dict(torch.load(Path(d) / CHECKPOINT_FILE, weights_only=True, map_location="cpu"))
    return True


def _wait_for_data(replay, coordinator, batch_size: int) -> float:
    """Learning starts once the replay holds a batch (SPEC §4); returns the seconds waited."""
    import ray

    t0 = time.perf_counter()
    while ray.get(replay.online_size.remote()) < batch_size:
        if ray.get(coordinator.should_stop.remote()):
            break
        time.sleep(0.2)
    return time.perf_counter() - t0


def _pace(coordinator, groups: int) -> tuple[bool, float]:
    """The robot clock before a group (SPEC §8): (budget covered, wall seconds waited for robot time)."""
    import ray

    from ..core.clock import DONE, WAIT

    t0 = time.perf_counter()
    state = ray.get(coordinator.learner_state.remote(groups))
    while state == WAIT:
        if ray.get(coordinator.should_stop.remote()):
            break
        time.sleep(0.005)
        state = ray.get(coordinator.learner_state.remote(groups))
    waited = time.perf_counter() - t0
    if waited > 1e-3:
        coordinator.waited.remote("learner", waited)
    return state == DONE, waited


def _start_learner(config: dict, rank: int) -> Learner:
    """This worker's learner on its device, from the last checkpoint or rank 0's fresh parameters; says so."""
    import ray
    import ray.train.torch

    device = ray.train.torch.get_device()  # the CPU without use_gpu: then nothing moves
    builder = config["builder"]
    learner = builder.learner(builder.policy(config["policy_dir"]), device=device)
    restored = _restore(learner)
    if not restored:
        learner.broadcast_parameters()
    if rank == 0:
        ray.get(config["coordinator"].resync_learner.remote(learner.groups))  # a restored learner goes on in step
        if restored:  # rollout acts with, and the run ends on, the restored actor, never the SFT start's
            ray.get(config["store"].publish.remote(learner.groups, learner.actor_numpy_state()))
    # The pid lets an operator (or a fault test) find this worker; restored_from shows a group restart.
    config["coordinator"].push_learner.remote({"learner/started": rank, "learner/pid": os.getpid(),
                                               "learner/device": str(device), "time": time.time(),
                                               "learner/node": ray.get_runtime_context().get_node_id(),
                                               "learner/restored_from": learner.groups if restored else None})
    return learner


def _reset_actor(learner: Learner, replay, world: int) -> dict[str, float]:
    """The actor reset of ``LearnerConfig.actor_reset_group``: a fresh actor trained on demo-buffer batches drawn
    a chunk at a time (every worker its own rows, the same steps, gradients averaged)."""
    import ray

    steps, per_worker = learner.config.actor_reset_steps, max(1, RESET_BATCH // world)
    chunks = (ray.get(replay.sample.remote(k, per_worker, (1.0,) * k)) for k in chunk_sizes(steps))
    return retrain_actor(learner, chunks, steps, seed=learner.config.actor_reset_group)


def train_loop_per_worker(config: dict) -> None:
    import ray
    import ray.train

    ctx = ray.train.get_context()
    rank, world = ctx.get_world_rank(), ctx.get_world_size()
    torch.set_num_threads(max(1, config.get("torch_threads", 1)))
    lcfg = config["builder"].cfg.learner
    learner = _start_learner(config, rank)
    device = learner.device
    replay, coordinator = config["replay"], config["coordinator"]
    publisher = Publisher(config["store"])
    max_groups = config.get("max_groups")
    per_worker = lcfg.batch_size // world
    n_batches = lcfg.critic_updates + lcfg.actor_updates
    every = config["checkpoint_every"]
    metrics: dict = {}
    bad: list[str] = []
    slowdown = config.get("slowdown_s", 0.0)
    while True:
        stop, paced_wait = False, 0.0
        if rank == 0:
            stop = ray.get(coordinator.should_stop.remote()) or (max_groups is not None and learner.groups >= max_groups)
            if not stop:
                stop, paced_wait = _pace(coordinator, learner.groups)
        if _broadcast_flag(stop, world, device):
            break
        t0 = time.perf_counter()
        wait = 0.0
        if rank == 0:
            wait = _wait_for_data(replay, coordinator, lcfg.batch_size)
            sizes = ray.get(replay.begin_group.remote())
        _barrier(world)
        t1 = time.perf_counter()
        reset = _reset_actor(learner, replay, world) if lcfg.actor_reset_group == learner.groups > 0 else {}
        batches = ray.get(replay.sample.remote(n_batches, per_worker, lcfg.demo_shares()))
        t2 = time.perf_counter()
        metrics = {**learner.update_group(batches), **reset}
        t3 = time.perf_counter()
        bad = [k for k in ("loss/q", "loss/v", "loss/actor") if k in metrics and not math.isfinite(metrics[k])]
        if bad:
            # Keep the last good checkpoint and weights: stop here, with the reason.
            if rank == 0:
                coordinator.push_learner.remote({"learner/error": f"non-finite {', '.join(bad)} at group "
                                                                  f"{learner.groups}; learner stopped"})
                coordinator.stop.remote()
            break
        if rank == 0 and metrics["learner/actor_updated"]:
            publisher.publish(learner.groups, learner.actor_numpy_state(config["publish_dtype"]))
        if slowdown:
            time.sleep(slowdown)  # a slower machine, on purpose (the pacing test and benchmark)
        t4 = time.perf_counter()
        metrics.update({"time/group_s": t4 - t0, "time/sample_s": t2 - t1, "time/publish_s": t4 - t3,
                        "time/learner_wait_s": wait, "time/learner_pace_wait_s": paced_wait,
                        "learner/world_size": world})
        if rank == 0:
            metrics.update({f"replay/{k}_size": v for k, v in (("online", sizes["online_size"]),
                                                               ("demo", sizes["demo_size"]))})
            metrics["time"] = time.time()
            coordinator.push_learner.remote(metrics)
        if learner.groups % every == 0:
            _report(learner, {"groups": learner.groups}, rank, with_checkpoint=True, run_id=config.get("mlflow_run_id"))
    # The last version is the store's before the driver reads it, in float32 (the run's policy as trained) unless
    # the last group went bad (then the last good publication, as it was sent).
    publisher.flush(None if bad else learner.actor_numpy_state())
    # A last checkpoint of the final weights, unless the last group was already saved (or was bad).
    _report(learner, {"groups": learner.groups}, rank,
            with_checkpoint=bool(metrics) and not bad and learner.groups % every != 0,
            run_id=config.get("mlflow_run_id"))


def torch_trainer(online):
    """The learner's TorchTrainer for ``online`` (launch.OnlineRun: its config, services, tracker and run root)."""
    from ray.train import FailureConfig, RunConfig, ScalingConfig
    from ray.train.torch import TorchTrainer

    cfg = online.cfg
    loop_config = {"policy_dir": str(online.policy_dir), "builder": online.builder,
                   "replay": online.replay, "store": online.store, "coordinator": online.coordinator,
                   "checkpoint_every": cfg.checkpoint_every, "max_groups": cfg.budget.groups,
                   "slowdown_s": cfg.learner_slowdown_s, "publish_dtype": cfg.publish_dtype,
                   "mlflow_run_id": online.tracker.run_id if online.tracker else None}
    # The same name and storage path on every job of a run: fit() then restores the last checkpoint
    # (Ray Train v2 restore), and a killed worker restarts the group from it (FailureConfig). On a store's
    # root the checkpoints are written there by Ray Train itself: a fresh node restores them.
    storage_path, storage_fs = online.root.train_storage()
    return TorchTrainer(
        train_loop_per_worker, train_loop_config=loop_config,
        scaling_config=ScalingConfig(num_workers=cfg.learner_workers, use_gpu=cfg.use_gpu,
                                     resources_per_worker=cfg.learner_placement.per_worker()),
        run_config=RunConfig(name="learner", storage_path=storage_path, storage_filesystem=storage_fs,
                             failure_config=FailureConfig(max_failures=cfg.learner_max_failures)))
