"""Offline checks of the cluster-launcher YAML: Ray's own ``prepare_config`` + ``validate_config`` (what
``ray up`` applies before it touches AWS), then what a run depends on: the head schedules nothing, a GPU
group exists, /dev/shm holds the object store, the dashboard is never public. No cloud account, no network.
"""

from __future__ import annotations

import copy
import re

import pytest

from .cluster_common import AWS, DASHBOARD_PORT, LOOPBACK, docker_bytes, load, readme_egl_packages

# -- (a) the cluster-launcher YAML ---------------------------------------------------------

@pytest.fixture(scope="module")
def aws() -> dict:
    return load(AWS)


@pytest.fixture(scope="module")
def aws_prepared(aws) -> dict:
    from ray.autoscaler._private.util import prepare_config, validate_config

    cfg = prepare_config(copy.deepcopy(aws))
    validate_config(cfg)  # raises jsonschema.ValidationError / ValueError on a bad config
    return cfg


def worker_types(cfg: dict) -> dict:
    return {k: v for k, v in cfg["available_node_types"].items() if k != cfg["head_node_type"]}


def setup_commands(cfg: dict, node_type: str) -> list[str]:
    """The setup commands the launcher runs on a node of this type (after prepare_config)."""
    if node_type == cfg["head_node_type"]:
        return cfg["head_setup_commands"]
    return cfg["available_node_types"][node_type].get("worker_setup_commands", cfg["worker_setup_commands"])


def test_launcher_passes_ray_validation(aws_prepared):
    assert aws_prepared["head_node_type"] in aws_prepared["available_node_types"]


def test_ray_validation_rejects_a_misspelled_key(aws):
    import jsonschema
    from ray.autoscaler._private.util import prepare_config, validate_config

    bad = copy.deepcopy(aws)
    head = bad["available_node_types"]["head"]
    head["resource"] = head.pop("resources")
    with pytest.raises(jsonschema.ValidationError):
        validate_config(prepare_config(bad))


def test_head_schedules_nothing(aws_prepared):
    head = aws_prepared["available_node_types"][aws_prepared["head_node_type"]]
    assert head["resources"] == {"CPU": 0}
    assert head["max_workers"] == 0


def test_gpu_group_for_the_learner_and_cpu_group_for_rollout(aws_prepared):
    workers = worker_types(aws_prepared)
    gpu = [t for t in workers.values() if t["resources"].get("GPU", 0) >= 1]
    cpu = [t for t in workers.values() if not t["resources"].get("GPU") and t["resources"].get("CPU", 0) > 0]
    assert gpu and all(t["min_workers"] == 0 and t["max_workers"] >= 1 for t in gpu)
    assert cpu and any(t["min_workers"] >= 1 for t in cpu)
    # `--rollout-resources sim=1` (docs/CLUSTER.md): only the CPU group advertises robots.
    assert all(t["resources"].get("sim", 0) >= 1 for t in cpu)
    assert not any("sim" in t["resources"] for t in gpu)
    assert sum(t["min_workers"] for t in workers.values()) <= aws_prepared["max_workers"]


def _opens(rule: dict, port: int) -> bool:
    if str(rule.get("IpProtocol")) == "-1":
        return bool(rule.get("IpRanges") or rule.get("Ipv6Ranges"))
    return rule.get("FromPort", -1) <= port <= rule.get("ToPort", -1)


def test_dashboard_is_not_public(aws_prepared):
    head_cmds = " ".join(aws_prepared["head_start_ray_commands"])
    hosts = re.findall(r"--dashboard-host[= ](\S+)", head_cmds)
    # The defaults bind 0.0.0.0; the config must override that with loopback.
    assert hosts and set(hosts) <= LOOPBACK, hosts
    rules = aws_prepared["provider"].get("security_group", {}).get("IpPermissions", [])
    assert not [r for r in rules if _opens(r, DASHBOARD_PORT)]
    options = " ".join(aws_prepared["docker"].get("run_options", []))
    assert not re.search(rf"(-p|--publish)[= ]\S*{DASHBOARD_PORT}", options)
    assert aws_prepared["auth_mode"] == "token"


def test_object_store_fits_in_shm(aws_prepared):
    sizes = [o.split("=", 1)[1] for o in aws_prepared["docker"]["run_options"] if o.startswith("--shm-size=")]
    assert len(sizes) == 1, "set --shm-size: Docker's default /dev/shm is 64 MiB"
    shm = docker_bytes(sizes[0])
    for key in ("head_start_ray_commands", "worker_start_ray_commands"):
        stores = re.findall(r"--object-store-memory[= ](\d+)", " ".join(aws_prepared[key]))
        # Without it Ray takes 30% of RAM, which exceeds /dev/shm and lands on /tmp.
        assert stores and all(int(s) <= shm for s in stores), (key, stores, shm)


def test_nodes_install_pinned_torch_before_the_package(aws_prepared):
    egl = readme_egl_packages()
    for name in aws_prepared["available_node_types"]:
        cmds = setup_commands(aws_prepared, name)
        torch = [i for i, c in enumerate(cmds) if re.search(r"pip install .*\btorch==2\.13\.0\b", c)]
        package = [i for i, c in enumerate(cmds) if re.search(r"pip install .*-e ", c)]
        assert torch and package and torch[0] < package[0], (name, cmds)
        assert not [c for c in cmds if re.search(r"pip install .*torchvision", c)], name
        apt = " ".join(c for c in cmds if "apt-get install" in c)
        assert all(p in apt.split() for p in egl), (name, egl)
        gpu = aws_prepared["available_node_types"][name]["resources"].get("GPU", 0)
        # The CPU index would put the CPU build on a GPU node.
        assert not gpu or "whl/cpu" not in cmds[torch[0]], name
    assert "-e MUJOCO_GL=egl" in aws_prepared["docker"]["run_options"]
