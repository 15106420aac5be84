"""A real multi-node Ray cluster for the tests: Ray's own ``ray.cluster_utils.Cluster`` (a head and two more
raylets on this machine, each with its own object store and resources) in a process of its own, driven by lines on
its stdin (``remove NODE``, ``add NODE``, ``quit``), so a test can lose a node while a run goes on.

The nodes: ``head`` (where the driver joins), and of ``robot`` (advertises ``sim``: what ``--rollout-resources
sim=1`` asks for), ``learner`` (advertises ``learner``: ``--learner-resources learner=1``) and ``replay``
(``--replay-resources replay=1``) those a test names."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass

#: Each node's resources (logical CPUs are what placements count; this machine has 2 real cores).
NODES = {"head": {"num_cpus": 2}, "robot": {"num_cpus": 1, "resources": {"sim": 1}},
         "learner": {"num_cpus": 2, "resources": {"learner": 1},
                     # benchmarks/gpu_smoke.sh: the learner node holds the machine's GPU (``--use-gpu`` asks for one)
                     "num_gpus": int(os.environ.get("RAPOLICY_TEST_LEARNER_GPUS", 0))},
         "replay": {"num_cpus": 1, "resources": {"replay": 1}}}
#: Object store bytes per node (Ray's minimum is 75 MB; the debug actor's weights are kilobytes;
#: benchmarks/weights.py asks for more through the environment).
STORE_BYTES = int(os.environ.get("RAPOLICY_TEST_STORE_BYTES", 100 * 2**20))


def _serve(names: list[str]) -> None:
    import ray
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={**NODES["head"], "object_store_memory": STORE_BYTES})
    nodes = {"head": cluster.head_node}
    for name in names:
        nodes[name] = cluster.add_node(**NODES[name], object_store_memory=STORE_BYTES)
    cluster.wait_for_nodes()
    print(json.dumps({"address": cluster.address, "nodes": {k: n.node_id for k, n in nodes.items()}}), flush=True)
    for line in sys.stdin:
        cmd, *arg = line.split()
        if cmd == "quit":
            break
        if cmd == "remove":
            cluster.remove_node(nodes.pop(arg[0]))
            print(json.dumps({"removed": arg[0]}), flush=True)
        elif cmd == "add":
            nodes[arg[0]] = cluster.add_node(**NODES[arg[0]], object_store_memory=STORE_BYTES)
            cluster.wait_for_nodes()
            print(json.dumps({"added": arg[0], "node": nodes[arg[0]].node_id}), flush=True)
    ray.shutdown()
    cluster.shutdown()


@dataclass
class MultiNodeCluster:
    process: subprocess.Popen
    address: str
    #: Node name -> Ray node id, as the cluster made them.
    nodes: dict[str, str]

    def command(self, line: str) -> dict:
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()
        return json.loads(self.process.stdout.readline())

    def env(self) -> dict[str, str]:
        """The environment of a driver that joins this cluster (``init_ray`` reads RAY_ADDRESS)."""
        return {**with_repo_on_path(), "RAY_ADDRESS": self.address}

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.stdin.write("quit\n")
            self.process.stdin.flush()
            try:
                self.process.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.process.kill()


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def with_repo_on_path() -> dict[str, str]:
    """This environment with the repository root on PYTHONPATH: every node's workers import the tests' user parts
    (``--env tests.user_parts:...``) as a job's workers import its working dir."""
    path = os.pathsep.join(p for p in (ROOT, os.environ.get("PYTHONPATH")) if p)
    return {**os.environ, "PYTHONPATH": path}


def start_cluster(names=("robot", "learner")) -> MultiNodeCluster:
    """The head and the nodes ``names`` (of NODES), up and every node registered."""
    proc = subprocess.Popen([sys.executable, "-m", "tests.multinode", *names], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, cwd=ROOT, env=with_repo_on_path())
    line = proc.stdout.readline()
    if not line:
        raise RuntimeError(f"the test cluster did not start (exit {proc.wait()})")
    up = json.loads(line)
    return MultiNodeCluster(proc, up["address"], up["nodes"])


if __name__ == "__main__":
    _serve(sys.argv[1:])
