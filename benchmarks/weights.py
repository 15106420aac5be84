"""Weights of a VLA's size through the object store (issue 44): publish cost, publish-to-use latency, the object
store's memory and the robot's idle time, one node and across nodes, the session-34 path against the Publisher.

    python benchmarks/weights.py [--sizes 10,100,300] [--publications 6] [--store-gb 3]
                                 [--dtypes fp32,bf16] [--where one,across] [--paths blocking,publisher]
                                 [--robot-load views,copy]

One run, every cell side by side (these machines are noisy: read ratios). A
three-node ``ray.cluster_utils.Cluster`` (tests/multinode.py's: head, robot,
learner; ``--store-gb`` of object store each). For each actor size (millions
of parameters, in 4M-parameter arrays as a network's layers are), dtype
(fp32; bf16 as ``publish_dtype=bfloat16`` sends it: the learner's float32 tensors rounded by
``core/wire.encode`` at every publication, the robot widening them back in its ``WeightPoller``) and topology (every process on the head; the
learner on the learner node, the robot on the robot node, the store on the
head), a learner actor publishes a new version every 2 s (one update group
on the paced clock, SPEC §8) through the project's ``WeightStore`` actor, by
one of two paths:

* ``blocking``: session 34's, ``ray.get(store.publish.remote(v, copy of the state))``;
* ``publisher``: ``distributed/weights.py``'s ``Publisher`` (no copy, one publication in flight).

A robot actor on its node asks the store at every 0.5 s decision through the
project's ``WeightPoller`` (as every rollout does) and loads each new
version into its own tensors (``views``: as ``Policy.load_actor_state_dict`` does; ``copy``: each array copied
first, as it did before session 37). Columns: the learner's seconds blocked per publication (mean), its
share of the 2 s group, publish-to-use latency at the robot (median, max),
the robot's time spent on weights over its time (and its longest single
call: a decision that waited on a transfer shows there), the most object store
memory in use while the versions come (every node's, over one version's
bytes; the last version's copy by value at the end not counted), what the
stores spilled to disk meanwhile (in versions), and the time of one actor
update at that size on this machine's CPU (batch 112, a 3-layer MLP of that
many parameters: what a group's 5 actor updates cost).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import numpy as np  # noqa: E402

GROUP_S = 2.0        # robot seconds per update group on the paced clock
DECISION_S = 0.5     # a decision of the robot between two questions to the store (a chunk of 5 steps at 10 Hz)
LAYER = 4_000_000    # parameters per array


WIRE = {"fp32": "float32", "bf16": "bfloat16"}  # the table's names of TrainConfig.publish_dtype's


def state_of(millions: int, seed: int) -> dict:
    """A learner's float32 parameters (torch tensors, as an actor's state dict holds them)."""
    import torch

    n, g = millions * 1_000_000, torch.Generator().manual_seed(seed)
    sizes = [LAYER] * (n // LAYER) + ([n % LAYER] if n % LAYER else [])
    return {f"layer{i}": torch.randn(s, generator=g) for i, s in enumerate(sizes)}


class BenchLearner:
    """Publishes ``millions`` parameters every ``GROUP_S`` through one of the two paths."""

    def __init__(self, store, millions: int, dtype: str, path: str):
        from rapolicy_ray.distributed.weights import Publisher

        self.store, self.path, self.publisher = store, path, Publisher(store)
        self.state, self.wire = state_of(millions, 0), WIRE[dtype]

    def run(self, publications: int) -> list[float]:
        import ray

        from rapolicy_ray.core.wire import encode

        blocked = []
        for v in range(1, publications + 1):
            t0 = time.perf_counter()
            self.state["layer0"][:1] += 1  # a new version: the update changed the weights in place
            if self.path == "blocking":
                sent = {k: a.copy() for k, a in encode(self.state, self.wire).items()}
                ray.get(self.store.publish.remote(v, sent))
            else:  # as train_loop.py: the state encoded (float32: views, no copy), then the Publisher's one put
                self.publisher.publish(v, encode(self.state, self.wire))
            blocked.append(time.perf_counter() - t0)
            time.sleep(max(0.0, GROUP_S - (time.perf_counter() - t0)))
        return blocked

    def flush(self) -> None:
        self.publisher.flush()


class BenchRobot:
    """Asks the store at every decision, as a rollout does, until it holds ``last``, and loads each new version into
    its own actor's tensors as ``Policy.load_actor_state_dict`` does (``views``: read straight from the store's arrays,
    session 37's) or with a copy of each array first (``copy``: the path before it)."""

    def __init__(self, store, millions: int, load: str):
        import torch

        from rapolicy_ray.distributed.weights import WeightPoller

        self.poller, self.load = WeightPoller(store), load
        self.actor = torch.nn.ParameterDict({k: torch.nn.Parameter(v, requires_grad=False)
                                             for k, v in state_of(millions, 1).items()})

    def _load(self, state: dict) -> None:
        import torch

        from rapolicy_ray.core.wire import tensors_of

        if self.load == "copy":
            self.actor.load_state_dict({k: torch.from_numpy(np.array(v)) for k, v in state.items()})
        else:
            self.actor.load_state_dict(tensors_of(state))

    def run(self, last: int, timeout_s: float) -> dict:
        t0, version, busy, longest = time.perf_counter(), 0, 0.0, 0.0
        while version < last and time.perf_counter() - t0 < timeout_s:
            t = time.perf_counter()
            got = self.poller(version)
            if got is not None:
                version = got[0]
                self._load(got[1])
            busy += time.perf_counter() - t
            longest = max(longest, time.perf_counter() - t)
            time.sleep(DECISION_S)
        wall = time.perf_counter() - t0
        return {"latencies": self.poller.latencies, "idle": busy / wall, "version": version, "longest": longest}


def store_mib(address: str) -> tuple[float, float]:
    """Object store memory in use and spilled to disk over the cluster at ``address``, MiB (what `ray memory
    --stats-only` prints; no public call). Named: without it Ray reads the newest cluster on this machine, another
    run's beside this one."""
    from ray._private.internal_api import memory_summary

    text = memory_summary(address=address, stats_only=True)
    used, spilled = (re.search(rf"{k} (\d+) MiB", text) for k in ("Plasma memory usage", "Spilled"))
    return float(used.group(1)) if used else float("nan"), float(spilled.group(1)) if spilled else 0.0


def update_s(millions: int) -> float:
    """One actor update (forward, backward, Adam) of a 3-layer MLP of about ``millions`` parameters, batch 112."""
    import torch

    h = int((millions * 1_000_000 / 3) ** 0.5)
    net = torch.nn.Sequential(*[torch.nn.Linear(h, h) for _ in range(3)])
    opt = torch.optim.Adam(net.parameters(), 1e-4)
    x = torch.randn(112, h)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        opt.zero_grad()
        net(x).square().mean().backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    return min(times[1:])


def cell(cluster, millions, dtype, across, path, load, publications, remote) -> dict:
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy as Affinity

    store_cls, learner_cls, robot_cls = remote
    on = {k: {"scheduling_strategy": Affinity(v, soft=False)} for k, v in cluster.nodes.items()}
    store = store_cls.options(**on["head"]).remote()
    robot = robot_cls.options(**on["robot" if across else "head"]).remote(store, millions, load)
    learner = learner_cls.options(**on["learner" if across else "head"]).remote(store, millions, dtype, path)
    before, spilled_before = store_mib(cluster.address)
    seen = robot.run.remote(publications, publications * GROUP_S + 120)
    running, held = learner.run.remote(publications), 0.0
    while not ray.wait([running], timeout=0.25)[0]:  # the most the stores hold while versions come and go
        held = max(held, store_mib(cluster.address)[0] - before)
    spilled = store_mib(cluster.address)[1] - spilled_before
    blocked = ray.get(running)
    got = ray.get(seen)
    ray.get(learner.flush.remote())
    for a in (learner, robot, store):
        ray.kill(a)
    time.sleep(1.0)  # the killed actors' objects freed before the next cell reads the store's memory
    mib = millions * (4 if dtype == "fp32" else 2)
    return {"blocked": float(np.mean(blocked)), "lat": got["latencies"], "idle": got["idle"], "held": held / mib,
            "got": got["version"], "longest": got["longest"], "spilled": spilled / mib}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--sizes", default="10,100,300", help="actor sizes, millions of parameters")
    p.add_argument("--publications", type=int, default=6)
    p.add_argument("--store-gb", type=float, default=3.0, help="object store per node")
    p.add_argument("--dtypes", default="fp32,bf16")
    p.add_argument("--where", default="one,across", help="one node, across nodes, or both")
    p.add_argument("--paths", default="blocking,publisher")
    p.add_argument("--robot-load", default="views", help="views (the robot's path), copy (before session 37), or both")
    args = p.parse_args()
    os.environ["RAPOLICY_TEST_STORE_BYTES"] = str(int(args.store_gb * 2**30))
    import ray

    from rapolicy_ray.distributed import services
    from tests.multinode import start_cluster

    cluster = start_cluster()
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        remote = (ray.remote(num_cpus=0)(services.WeightStore), ray.remote(num_cpus=0)(BenchLearner),
                  ray.remote(num_cpus=0, max_concurrency=2)(BenchRobot))
        print(f"{os.cpu_count()} cores; a version every {GROUP_S:g} s; {args.publications} versions per cell\n")
        print("| size | dtype | where | path | robot loads | learner blocked per version | of a 2 s group | "
              "publish-to-use (median / max) | robot time on weights (longest call) | object stores at most (versions) "
              "| spilled (versions) | one actor update |")
        print("| --- " * 12 + "|")
        for millions in (int(s) for s in args.sizes.split(",")):
            upd = update_s(millions)
            for dtype in args.dtypes.split(","):
                for across in (w == "across" for w in args.where.split(",")):
                    for path, load in ((p, ld) for p in args.paths.split(",") for ld in args.robot_load.split(",")):
                        c = cell(cluster, millions, dtype, across, path, load, args.publications, remote)
                        lat = c["lat"] or [float("nan")]
                        where = "across nodes" if across else "one node"
                        print(f"| {millions}M | {dtype} | {where} | {path} | {load} | "
                              f"{c['blocked'] * 1000:.0f} ms | {c['blocked'] / GROUP_S:.1%} | "
                              f"{np.median(lat) * 1000:.0f} / {np.max(lat) * 1000:.0f} ms | {c['idle']:.2%} "
                              f"({c['longest'] * 1000:.0f} ms) | "
                              f"{c['held']:.1f} | {c['spilled']:.1f} | {upd:.2f} s |", flush=True)
    finally:
        ray.shutdown()
        cluster.stop()


if __name__ == "__main__":
    main()
