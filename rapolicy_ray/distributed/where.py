"""Where a run's processes are: its services pinned to the driver's node, and each process's node as Ray reports it
to that process (``RUN_DIR/placement.json``), so that a multi-node run says where it put the robot, the replay and
the learner.

The replay writes its shards under the run directory, on the disk of the node
it runs on, and the driver (and a later ``--resume``) reads them there. So the
replay, the weight store and the coordinator ask for the driver's node
(``on_driver_node``: hard affinity; a soft one let Ray place the first actor
on another node while the driver's node had no worker up yet, measured on
tests/multinode.py's cluster: 1 of 4; the run ends with its driver's node
anyway). The rollout actors and the learner workers go where their placements
send them (``--rollout-resources``, ``--learner-resources``).

Each actor answers ``node_id`` from its runtime context (remote.py's
``Located``), each learner worker reports its own at start
(``learner/node``), and ``ray.nodes()`` (the GCS's node table; the state
API's HTTP server is not there when a local Ray runs without its dashboard)
says what each node offers.
"""

from __future__ import annotations

import json
from pathlib import Path

#: Resources every node has (not what a placement asks for by name).
UNNAMED = ("memory", "object_store_memory")


def on_driver_node() -> dict:
    """``.options(...)`` that place an actor on the driver's node (and restart it only there)."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    return {"scheduling_strategy": NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)}


def nodes() -> dict[str, dict]:
    """Node id -> whether it is alive, the head, and its resources (CPU, GPU and custom ones)."""
    import ray

    return {n["NodeID"]: {"alive": bool(n["Alive"]), "head": "node:__internal_head__" in n["Resources"],
                          "resources": {k: v for k, v in n["Resources"].items()
                                        if not k.startswith("node:") and k not in UNNAMED}}
            for n in ray.nodes()}


def record(run_dir, actors: dict, learner_nodes: list[str], log=print) -> dict:
    """``actors`` (role -> handle with ``node_id``) and the learner workers' nodes into ``run_dir/placement.json``,
    with the node table; one line says where each role runs."""
    import ray

    roles = dict(zip(actors, ray.get([a.node_id.remote() for a in actors.values()])))
    where = {"driver_node": ray.get_runtime_context().get_node_id(), "nodes": nodes(),
             "roles": {**{k: [v] for k, v in roles.items()}, "learner": list(learner_nodes)}}
    Path(run_dir, "placement.json").write_text(json.dumps(where, indent=1) + "\n")
    label = {n: "head" if d["head"] else n[:8] for n, d in where["nodes"].items()}
    log("placement: " + ", ".join(f"{role} on {'+'.join(sorted({label.get(n, str(n)[:8]) for n in ns}))}"
                                  for role, ns in where["roles"].items()))
    return where
