"""Offline checks of the KubeRay manifests: no CRD file is available offline, so a small checker of the
ray.io/v1 fields they use (unknown keys are errors, as with kubectl's strict field validation), then what a
run depends on, and that the RayJob entrypoint uses only flags jobs/train.py accepts.
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
from dataclasses import dataclass

import pytest
import yaml

from .cluster_common import RAYCLUSTER, RAYJOB, ROOT, load, quantity

# -- (b) the KubeRay manifests: a checker of the ray.io/v1 fields they use -----------------

@dataclass(frozen=True)
class Req:  # a required field
    schema: object


@dataclass(frozen=True)
class MapOf:  # an object with free string keys
    schema: object


class Enum:
    def __init__(self, *values):
        self.values = values


ANY = object()  # Kubernetes structures the manifests do not use: not checked further
QTY = object()  # a resource quantity
NUM = (int, float)

METADATA = {"name": Req(str), "namespace": str, "labels": MapOf(str), "annotations": MapOf(str)}
RESOURCES = {"requests": MapOf(QTY), "limits": MapOf(QTY), "claims": ANY}
ENV_VAR = {"name": Req(str), "value": str, "valueFrom": ANY}
CONTAINER = {
    "name": Req(str), "image": Req(str), "imagePullPolicy": Enum("Always", "IfNotPresent", "Never"),
    "command": [str], "args": [str], "workingDir": str, "env": [ENV_VAR], "envFrom": ANY,
    "ports": [{"containerPort": Req(int), "name": str, "protocol": str}], "resources": RESOURCES,
    "volumeMounts": [{"name": Req(str), "mountPath": Req(str), "readOnly": bool, "subPath": str}],
    "lifecycle": ANY, "securityContext": ANY, "readinessProbe": ANY, "livenessProbe": ANY}
VOLUME = {"name": Req(str), "emptyDir": {"medium": str, "sizeLimit": QTY},
          "persistentVolumeClaim": {"claimName": Req(str), "readOnly": bool},
          "configMap": ANY, "secret": ANY, "hostPath": ANY}
POD_SPEC = {
    "containers": Req([CONTAINER]), "volumes": [VOLUME], "nodeSelector": MapOf(str), "affinity": ANY,
    "tolerations": [{"key": str, "operator": Enum("Exists", "Equal"), "value": str, "effect": str,
                     "tolerationSeconds": int}],
    "serviceAccountName": str, "securityContext": ANY, "imagePullSecrets": ANY, "restartPolicy": str,
    "terminationGracePeriodSeconds": int}
POD_TEMPLATE = {"metadata": {k: v for k, v in METADATA.items() if k != "name"}, "spec": Req(POD_SPEC)}
GROUP_COMMON = {"rayStartParams": MapOf(str), "template": Req(POD_TEMPLATE), "resources": MapOf(str),
                "labels": MapOf(str)}
HEAD_GROUP = {**GROUP_COMMON, "serviceType": Enum("ClusterIP", "NodePort", "LoadBalancer"),
              "headService": ANY, "enableIngress": bool}
WORKER_GROUP = {**GROUP_COMMON, "groupName": Req(str), "replicas": int, "minReplicas": Req(int),
                "maxReplicas": Req(int), "idleTimeoutSeconds": int, "numOfHosts": int, "scaleStrategy": ANY,
                "suspend": bool}
CLUSTER_SPEC = {
    "headGroupSpec": Req(HEAD_GROUP), "workerGroupSpecs": [WORKER_GROUP], "rayVersion": str,
    "enableInTreeAutoscaling": bool,
    "autoscalerOptions": {"upscalingMode": Enum("Default", "Aggressive", "Conservative"),
                          "idleTimeoutSeconds": int, "resources": RESOURCES, "image": str,
                          "imagePullPolicy": str, "env": [ENV_VAR], "envFrom": ANY, "volumeMounts": ANY,
                          "securityContext": ANY, "version": str},
    "authOptions": {"mode": Enum("disabled", "token"), "secretName": str, "enableK8sTokenAuth": bool},
    "headServiceAnnotations": MapOf(str), "suspend": bool, "managedBy": str,
    "gcsFaultToleranceOptions": ANY, "upgradeStrategy": ANY}
JOB_SPEC = {
    "entrypoint": str, "runtimeEnvYAML": str, "shutdownAfterJobFinishes": bool,
    "ttlSecondsAfterFinished": int, "activeDeadlineSeconds": int, "backoffLimit": int,
    "rayClusterSpec": CLUSTER_SPEC, "clusterSelector": MapOf(str),
    "submissionMode": Enum("K8sJobMode", "HTTPMode", "InteractiveMode", "SidecarMode"),
    "submitterPodTemplate": ANY, "submitterConfig": {"backoffLimit": int}, "entrypointNumCpus": NUM,
    "entrypointNumGpus": NUM, "entrypointResources": str, "jobId": str, "metadata": MapOf(str),
    "suspend": bool, "managedBy": str, "deletionPolicy": str, "deletionStrategy": ANY}


def manifest_schema(kind: str, spec: dict) -> dict:
    return {"apiVersion": Req(Enum("ray.io/v1")), "kind": Req(Enum(kind)), "metadata": Req(METADATA),
            "spec": Req(spec)}


def _type_ok(value, schema) -> bool:
    integer = schema is int or (isinstance(schema, tuple) and int in schema)
    if integer and isinstance(value, bool):  # YAML true is not an integer field
        return False
    return isinstance(value, schema)


def walk(value, schema, path: str, errors: list[str]) -> None:
    """Check ``value`` against the field schema above, appending one message per problem."""
    if isinstance(schema, Req):
        schema = schema.schema
    if schema is ANY:
        return
    if schema is QTY:
        try:
            quantity(value)
        except ValueError as e:
            errors.append(f"{path}: {e}")
    elif isinstance(schema, Enum):
        if value not in schema.values:
            errors.append(f"{path}: {value!r} is not one of {schema.values}")
    elif isinstance(schema, (MapOf, dict)):
        if not isinstance(value, dict):
            errors.append(f"{path}: expected an object, got {type(value).__name__}")
        elif isinstance(schema, MapOf):
            for k, v in value.items():
                walk(v, schema.schema, f"{path}.{k}", errors)
        else:
            _walk_object(value, schema, path, errors)
    elif isinstance(schema, list):
        if not isinstance(value, list):
            errors.append(f"{path}: expected a list, got {type(value).__name__}")
        else:
            for i, item in enumerate(value):
                walk(item, schema[0], f"{path}[{i}]", errors)
    elif not _type_ok(value, schema):
        errors.append(f"{path}: expected {getattr(schema, '__name__', schema)}, got {type(value).__name__} "
                      f"({value!r})")


def _walk_object(value: dict, schema: dict, path: str, errors: list[str]) -> None:
    for k in value:
        if k not in schema:
            errors.append(f"{path}.{k}: unknown field")
    for k, sub in schema.items():
        if k in value:
            walk(value[k], sub, f"{path}.{k}", errors)
        elif isinstance(sub, Req):
            errors.append(f"{path}.{k}: required field missing")


def _groups(spec: dict) -> list[tuple[str, dict]]:
    head = [("headGroupSpec", spec.get("headGroupSpec") or {})]
    return head + [(f"workerGroupSpecs[{i}]", g) for i, g in enumerate(spec.get("workerGroupSpecs") or [])]


def _ray_container(group: dict) -> dict:
    """KubeRay's Ray container is the first one."""
    return ((group.get("template") or {}).get("spec") or {}).get("containers", [{}])[0]


def _resources(container: dict, which: str) -> dict:
    return {k: quantity(v) for k, v in ((container.get("resources") or {}).get(which) or {}).items()}


def check_container_resources(container: dict, path: str) -> list[str]:
    errors = []
    requests, limits = _resources(container, "requests"), _resources(container, "limits")
    for key, req in requests.items():
        if key in limits and req > limits[key]:
            errors.append(f"{path}: request {key} {req:g} exceeds its limit {limits[key]:g}")
        if "/" in key and (key not in limits or req != limits[key]):
            errors.append(f"{path}: extended resource {key} needs a limit equal to its request")
    return errors


def check_shm(group: dict, path: str) -> list[str]:
    """/dev/shm is a memory-backed emptyDir with a sizeLimit that holds the object store."""
    container = _ray_container(group)
    volumes = {v.get("name"): v for v in (group["template"]["spec"].get("volumes") or [])}
    mounts = {m.get("mountPath"): m.get("name") for m in container.get("volumeMounts") or []}
    errors = [f"{path}: volumeMount {n!r} has no volume" for n in mounts.values() if n not in volumes]
    shm = (volumes.get(mounts.get("/dev/shm")) or {}).get("emptyDir")
    if shm is None:
        return errors + [f"{path}: no emptyDir mounted at /dev/shm (the object store would go to disk)"]
    if shm.get("medium") != "Memory" or "sizeLimit" not in shm:
        return errors + [f"{path}: the /dev/shm emptyDir needs medium: Memory and a sizeLimit"]
    store = (group.get("rayStartParams") or {}).get("object-store-memory")
    if not str(store).isdigit() or int(store) > quantity(shm["sizeLimit"]):
        errors.append(f"{path}: object-store-memory {store} must be set and fit in /dev/shm {shm['sizeLimit']}")
    if quantity(shm["sizeLimit"]) >= _resources(container, "limits").get("memory", 0):
        errors.append(f"{path}: /dev/shm counts against the memory limit, which must exceed it")
    return errors


def check_head_not_public(head: dict, path: str) -> list[str]:
    errors = []
    kinds = {head.get("serviceType"), ((head.get("headService") or {}).get("spec") or {}).get("type")}
    for kind in kinds - {None, "ClusterIP"}:
        errors.append(f"{path}: head service type {kind} exposes the job API (8265); use ClusterIP")
    if head.get("enableIngress"):
        errors.append(f"{path}: enableIngress exposes the dashboard")
    if (head.get("rayStartParams") or {}).get("num-cpus") != "0":
        errors.append(f"{path}: the head must not schedule work: rayStartParams num-cpus \"0\"")
    return errors


def check_cluster_spec(spec: dict, path: str) -> list[str]:
    """The properties the manifests promise beyond field types."""
    errors = check_head_not_public(spec.get("headGroupSpec") or {}, f"{path}.headGroupSpec")
    gpu_groups, cpu_groups = 0, 0
    for name, group in _groups(spec):
        container = _ray_container(group)
        errors += check_container_resources(container, f"{path}.{name}")
        errors += check_shm(group, f"{path}.{name}")
        if name != "headGroupSpec":
            has_gpu = _resources(container, "limits").get("nvidia.com/gpu", 0) >= 1
            gpu_groups += has_gpu
            cpu_groups += not has_gpu
    if not gpu_groups:
        errors.append(f"{path}: no worker group has an nvidia.com/gpu limit (the learner's group)")
    if not cpu_groups:
        errors.append(f"{path}: no CPU-only worker group (rollout / simulation)")
    return errors


def shared_mounts(spec: dict) -> set[str]:
    """Mount paths of PersistentVolumeClaims mounted in every group's Ray container."""
    per_group = []
    for _, group in _groups(spec):
        pvcs = {v["name"] for v in group["template"]["spec"].get("volumes") or [] if "persistentVolumeClaim" in v}
        mounts = _ray_container(group).get("volumeMounts") or []
        per_group.append({m["mountPath"] for m in mounts if m.get("name") in pvcs})
    return set.intersection(*per_group) if per_group else set()


class _StrictParser(argparse.ArgumentParser):
    """jobs/train.py's arguments, raising instead of exiting, and no abbreviations: a
    manifest should spell each flag the way jobs/train.py defines it."""

    def error(self, message):
        raise ValueError(message)


def train_parser() -> argparse.ArgumentParser:
    from rapolicy_ray.cli import add_train_arguments

    p = _StrictParser(prog="jobs/train.py", allow_abbrev=False)
    add_train_arguments(p)
    return p


def check_entrypoint(entrypoint: str, path: str) -> list[str]:
    # The K8sJobMode submitter splices the entrypoint unquoted into its own shell line.
    if set(entrypoint) & set(";&|$`<>()\\\"'\n"):
        return [f"{path}: shell metacharacters would run in the submitter pod: {entrypoint!r}"]
    tokens = shlex.split(entrypoint)
    if tokens[:2] != ["python", "jobs/train.py"] or not (ROOT / tokens[1]).is_file():
        return [f"{path}: expected `python jobs/train.py ...`, got {tokens[:2]}"]
    try:
        args = train_parser().parse_args(tokens[2:])
    except ValueError as e:
        return [f"{path}: jobs/train.py rejects the arguments: {e}"]
    errors = []
    if not re.match(r"https?://", args.mlflow_uri or ""):
        errors.append(f"{path}: --mlflow-uri must name a tracking server (http[s]://), not {args.mlflow_uri!r}")
    if args.run_dir is not None and not args.run_dir.startswith("/"):
        errors.append(f"{path}: --run-dir must be absolute (the job runs in another directory)")
    return errors


def advertised(group: dict) -> dict:
    """A group's custom resources: rayStartParams.resources, KubeRay's JSON inside double quotes."""
    text = group.get("rayStartParams", {}).get("resources")
    return json.loads(json.loads(text)) if text else {}


def check_rollout_resources(spec: dict, path: str) -> list[str]:
    """Each custom resource the job's rollout actors ask for is advertised by a CPU (no GPU) worker group."""
    from rapolicy_ray.config.placement import parse_resources

    tokens = shlex.split(spec.get("entrypoint", ""))
    if "--rollout-resources" not in tokens[:-1]:
        return []
    wanted = parse_resources(tokens[tokens.index("--rollout-resources") + 1])
    groups = spec["rayClusterSpec"].get("workerGroupSpecs", [])
    cpu_groups = [g for g in groups if "nvidia.com/gpu" not in _ray_container(g)["resources"].get("limits", {})]
    return [f"{path}.entrypoint: --rollout-resources asks for {name!r}, which no CPU worker group advertises "
            "(rayStartParams.resources); the rollout actors would never be placed"
            for name in wanted if not any(advertised(g).get(name, 0) >= wanted[name] for g in cpu_groups)]


def check_job_paths(spec: dict, path: str) -> list[str]:
    """Run root on a volume every pod shares; no local working_dir (RayJob cannot upload one)."""
    env = yaml.safe_load(spec.get("runtimeEnvYAML") or "{}") or {}
    errors = []
    working_dir = env.get("working_dir")
    if working_dir is not None and "://" not in str(working_dir):
        errors.append(f"{path}.runtimeEnvYAML: working_dir {working_dir!r} is local; RayJob cannot upload it")
    shared = shared_mounts(spec.get("rayClusterSpec") or {})
    tokens = shlex.split(spec.get("entrypoint", ""))
    run_dir = tokens[tokens.index("--run-dir") + 1] if "--run-dir" in tokens[:-1] else None
    root = (env.get("env_vars") or {}).get("RAPOLICY_RUN_ROOT")
    if root is None and run_dir is None:
        errors.append(f"{path}: set RAPOLICY_RUN_ROOT or --run-dir (default ~/rapolicy-runs is per pod)")
    for name, value in (("RAPOLICY_RUN_ROOT", root), ("--run-dir", run_dir)):
        on_store = value is not None and str(value).startswith(("s3://", "gs://"))  # an object store: every pod's
        if value is not None and not on_store and not any(value == r or value.startswith(r.rstrip("/") + "/")
                                                          for r in shared):
            errors.append(f"{path}: {name} {value} is neither on a shared volume ({sorted(shared)}) nor a store's URI")
    # The store's credentials come from the pods' service account or node role, never from a file of the repo.
    secrets = sorted(set(env.get("env_vars") or {}) & {"AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY", "AWS_SESSION_TOKEN"})
    if secrets:
        errors.append(f"{path}: credentials in the manifest ({', '.join(secrets)}); use the pods' service account "
                      "(IRSA / workload identity) or the node's role")
    return errors


def check_raycluster(doc: dict) -> list[str]:
    errors: list[str] = []
    walk(doc, manifest_schema("RayCluster", CLUSTER_SPEC), "RayCluster", errors)
    return errors or check_cluster_spec(doc["spec"], "RayCluster.spec")


def check_rayjob(doc: dict) -> list[str]:
    errors: list[str] = []
    walk(doc, manifest_schema("RayJob", JOB_SPEC), "RayJob", errors)
    if errors:
        return errors
    spec, path = doc["spec"], "RayJob.spec"
    if "rayClusterSpec" not in spec:
        return [f"{path}: inline the cluster (rayClusterSpec) so that it is deleted with the job"]
    errors += check_cluster_spec(spec["rayClusterSpec"], f"{path}.rayClusterSpec")
    if not spec.get("shutdownAfterJobFinishes"):
        errors.append(f"{path}: shutdownAfterJobFinishes must be true (the GPU nodes would stay up)")
    errors += check_entrypoint(spec.get("entrypoint", ""), f"{path}.entrypoint")
    return errors + check_job_paths(spec, path) + check_rollout_resources(spec, path)


@pytest.fixture
def raycluster() -> dict:
    return load(RAYCLUSTER)


@pytest.fixture
def rayjob() -> dict:
    return load(RAYJOB)


def test_raycluster_manifest_passes_the_checker(raycluster):
    assert check_raycluster(raycluster) == []


def test_rayjob_manifest_passes_the_checker(rayjob):
    assert check_rayjob(rayjob) == []


def test_rayjob_runs_the_same_cluster_as_the_raycluster(raycluster, rayjob):
    assert rayjob["spec"]["rayClusterSpec"] == raycluster["spec"]


def test_jobs_train_builds_its_parser_from_add_train_arguments():
    # The checker parses the entrypoint with add_train_arguments; jobs/train.py must too.
    assert "add_train_arguments(p)" in (ROOT / "jobs" / "train.py").read_text()


def test_entrypoint_makes_a_valid_train_config(rayjob):
    from rapolicy_ray.cli import train_config_from_args

    args = train_parser().parse_args(shlex.split(rayjob["spec"]["entrypoint"])[2:])
    cfg = train_config_from_args(args)  # raises if, e.g., the worker count does not divide the batch
    assert cfg.task == "plug-charger" and cfg.learner_workers >= 1


def _cluster(doc: dict) -> dict:
    return doc["spec"]["rayClusterSpec"]


def _group(doc: dict, name: str) -> dict:
    return next(g for g in _cluster(doc)["workerGroupSpecs"] if g["groupName"] == name)


_set = dict.__setitem__


def _replace_in_entrypoint(doc: dict, old: str, new: str) -> None:
    assert old in doc["spec"]["entrypoint"]
    doc["spec"]["entrypoint"] = doc["spec"]["entrypoint"].replace(old, new)


BROKEN = {
    "misspelled key": (lambda d: _set(d["spec"], "shutdownAfterJobFinish", d["spec"].pop("shutdownAfterJobFinishes")),
                       "shutdownAfterJobFinish: unknown field"),
    "old apiVersion": (lambda d: _set(d, "apiVersion", "ray.io/v1alpha1"), "apiVersion"),
    "start param not a string": (lambda d: _set(_group(d, "cpu-rollout")["rayStartParams"], "object-store-memory",
                                                3000000000), "expected str"),
    "load balancer": (lambda d: _set(_cluster(d)["headGroupSpec"], "serviceType", "LoadBalancer"), "LoadBalancer"),
    "head schedules work": (lambda d: _set(_cluster(d)["headGroupSpec"]["rayStartParams"], "num-cpus", "2"),
                            "num-cpus"),
    "no GPU": (lambda d: [_ray_container(_group(d, "gpu-learner"))["resources"][k].pop("nvidia.com/gpu")
                          for k in ("requests", "limits")], "nvidia.com/gpu"),
    "request above limit": (lambda d: _set(_ray_container(_group(d, "cpu-rollout"))["resources"]["requests"], "cpu",
                                           "64"), "exceeds its limit"),
    "no /dev/shm": (lambda d: _ray_container(_group(d, "cpu-rollout"))["volumeMounts"].pop(0), "/dev/shm"),
    "/dev/shm on disk": (lambda d: _group(d, "gpu-learner")["template"]["spec"]["volumes"][0]["emptyDir"].pop("medium"),
                         "medium: Memory"),
    "unknown flag": (lambda d: _replace_in_entrypoint(d, "--quiet", "--quiet --use-tpu"), "unrecognized arguments"),
    "abbreviated flag": (lambda d: _replace_in_entrypoint(d, "--budget-minutes", "--budget-minute"),
                         "rejects the arguments"),
    "shell in entrypoint": (lambda d: _replace_in_entrypoint(d, "--quiet", "--quiet && echo done"), "shell"),
    "sqlite MLflow": (lambda d: _replace_in_entrypoint(d, "http://mlflow.mlflow.svc.cluster.local:5000",
                                                       "sqlite:////tmp/mlflow.db"), "--mlflow-uri"),
    "local working_dir": (lambda d: _set(d["spec"], "runtimeEnvYAML", d["spec"]["runtimeEnvYAML"] + "working_dir: .\n"),
                          "working_dir"),
    "run root not shared": (lambda d: _set(d["spec"], "runtimeEnvYAML", "env_vars: {RAPOLICY_RUN_ROOT: /tmp/runs}\n"),
                            "neither on a shared volume"),
    "credentials in the manifest": (lambda d: _set(d["spec"], "runtimeEnvYAML", "env_vars: {RAPOLICY_RUN_ROOT: "
                                                   "s3://b/runs, AWS_SECRET_ACCESS_KEY: x}\n"),
                                    "credentials in the manifest"),
    "robots not advertised": (lambda d: _group(d, "cpu-rollout")["rayStartParams"].pop("resources"),
                              "no CPU worker group advertises"),
    "robots on the GPU group": (lambda d: _set(_group(d, "gpu-learner")["rayStartParams"], "resources",
                                               _group(d, "cpu-rollout")["rayStartParams"].pop("resources")),
                                "no CPU worker group advertises"),
    "cluster kept": (lambda d: _set(d["spec"], "shutdownAfterJobFinishes", False), "shutdownAfterJobFinishes"),
}


@pytest.mark.parametrize("name", list(BROKEN))
def test_checker_rejects_a_broken_rayjob(rayjob, name):
    mutate, expected = BROKEN[name]
    mutate(rayjob)
    errors = check_rayjob(rayjob)
    assert errors and any(expected in e for e in errors), errors


def test_checker_rejects_a_broken_raycluster(raycluster):
    raycluster["spec"]["workerGroupSpecs"][0]["maxReplica"] = raycluster["spec"]["workerGroupSpecs"][0].pop(
        "maxReplicas")
    errors = check_raycluster(raycluster)
    assert any("maxReplica: unknown field" in e for e in errors)
    assert any("maxReplicas: required field missing" in e for e in errors)
