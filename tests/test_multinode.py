"""A run on a real three-node Ray cluster (tests/multinode.py): the robot on the node that advertises ``sim``, the
learner on the one that advertises ``learner``, the replay and the other services on the driver's node, each as Ray
reports it to the process (RUN_DIR/placement.json); the weights cross nodes through the object store, and the
run's numbers match a one-node run of the same seed."""

import json
import subprocess
import sys

import numpy as np
import pytest

from rapolicy_ray.policy.policy import Policy
from tests.multinode import start_cluster, with_repo_on_path

pytestmark = pytest.mark.slow

# 40-step episodes (tests.user_parts.make_short_robot): episodes end after the learner's first publications.
TRAIN = [sys.executable, "-m", "rapolicy_ray.cli", "train", "--task", "plug-charger", "--preset", "debug",
         "--groups", "10", "--seed", "3", "--quiet", "--env", "tests.user_parts:make_short_robot"]


@pytest.fixture(scope="module")
def cluster():
    c = start_cluster()
    yield c
    c.stop()


def train(run_root, env=None, extra=()):
    """A debug run under ``run_root`` (started, not waited for): ``finish`` gives its summary, placement and log."""
    return run_root, subprocess.Popen([*TRAIN, "--run-dir", str(run_root / "run"), "--mlflow-uri",
                                       f"sqlite:///{run_root}/m.db", *extra], env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)


def finish(started):
    run_root, proc = started
    out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err[-3000:]
    run = run_root / "run"
    return json.loads((run / "summary.json").read_text()), json.loads((run / "placement.json").read_text()), out


def test_a_run_places_robot_learner_and_replay_on_the_nodes_asked_and_matches_one_node(cluster, tmp_path):
    # Both at once (the one-node run on a local Ray of its own): the suite waits for the slower only.
    three = train(tmp_path / "three", cluster.env(),
                  ["--rollout-resources", "sim=1", "--learner-resources", "learner=1"])
    # The one-node run sends its weights in bfloat16 (publish_dtype): the robot acts with them, the run ends float32.
    one_node = train(tmp_path / "one", with_repo_on_path(), ["--set", "publish_dtype=bfloat16"])
    summary, where, log = finish(three)
    nodes = cluster.nodes
    assert where["roles"]["rollout-0"] == [nodes["robot"]]
    assert where["roles"]["learner"] == [nodes["learner"]]
    assert where["driver_node"] == nodes["head"]
    for role in ("replay", "weights", "coordinator"):
        assert where["roles"][role] == [nodes["head"]], role
    assert where["nodes"][nodes["robot"]]["resources"]["sim"] == 1 and "placement: " in log
    # The rollout acted with weights the learner published on another node: versions past the SFT start's.
    assert max(summary["policy_versions_used"]) > 0 and summary["final_version"] > 0
    one, local, _ = finish(one_node)
    assert set(sum(local["roles"].values(), [])) == {local["driver_node"]}
    # The same seed: the same SFT start (its demos, SFT and evaluation are deterministic), and the budget's ten
    # update groups.
    assert summary["sft_success"] == one["sft_success"]
    assert summary["groups"] == one["groups"] == 10
    assert max(one["policy_versions_used"]) > 0 and one["final_version"] > 0
    final = Policy.load(tmp_path / "one" / "run" / "final_policy")
    words = np.concatenate([p.detach().numpy().ravel() for p in final.actor.parameters()]).view(np.uint32)
    assert (words & 0xFFFF).any()  # not the bfloat16 copy the robot had: the learner's float32 weights
