import os
from pathlib import Path

# Headless rendering must be chosen before mujoco is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from rapolicy_ray.envs import make_env  # noqa: E402
from rapolicy_ray.experts import make_expert  # noqa: E402

ALL_TASKS = ["plug-charger", "pick-banana", "stack-blocks", "wipe-whiteboard", "five-task"]


@pytest.fixture
def state_env():
    """Factory of state-only envs, closed after the test."""
    made = []

    def make(task, **changes):
        env = make_env(task, render=False, **changes)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


def run_expert(env, seed, operator=None, noise=0.0, policy=None):
    """One episode with the expert (or ``policy(env) -> chunk``) proposing; returns the last info and chunks."""
    from rapolicy_ray.envs.chunking import execute_chunk

    expert = make_expert(env, noise=noise, seed=seed)
    env.reset(seed=seed)
    expert.reset(seed=seed)
    if operator is not None:
        operator.reset(seed=seed)
    results = []
    while True:
        chunk = policy(env) if policy is not None else (lambda k: expert.act())
        r = execute_chunk(env, chunk, operator, horizon=env.task.chunk_len)
        results.append(r)
        if r.terminated or r.truncated:
            return r.info, results


@pytest.fixture(autouse=True)
def _no_tracking_server(monkeypatch):
    """A tracking server named in the developer's MLFLOW_TRACKING_URI never receives the tests' runs."""
    import rapolicy_ray.experiment.tracking

    monkeypatch.setattr(rapolicy_ray.experiment.tracking, "ENV_TRACKING_URI", None)


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def s3_server():
    """A real S3 API server on 127.0.0.1 for the session (moto's standalone server, a process of its own).

    Its endpoint and test credentials are in the environment before Ray starts (``ray_local`` asks for this), so
    the actors and Ray Train reach it as a cluster's nodes reach their store; no test ever reaches AWS.
    """
    from tests.s3 import start_s3_server

    server = start_s3_server()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def ray_local(s3_server):
    """One real local Ray for the whole session (RESEARCH.md: 3 s to start)."""
    import ray

    os.environ.setdefault("RAY_TRAIN_ENABLE_PRINT_PATCH", "0")
    os.environ.setdefault("RAY_TRAIN_HEALTH_CHECK_INTERVAL_S", "0.5")
    # The workers import the tests' own user parts (tests/user_parts.py, `--env tests.user_parts:...`) as a
    # job's workers import its --working-dir: the repository root on their path.
    root = str(Path(__file__).resolve().parents[1])
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    ray.init(address="local", num_cpus=4, include_dashboard=False, log_to_driver=False, namespace="test")
    yield ray
    ray.shutdown()


#: Fixtures that start a real cluster or server: a test that asks for one is in the whole suite, not the fast tier.
CLUSTER_FIXTURES = {"ray_local", "s3_server"}


def pytest_collection_modifyitems(config, items):
    """``-m "not cluster"`` (``make test-fast``): the tests that need no Ray cluster, S3 server or training run;
    the learning check and tests marked ``slow`` (a run, a subprocess of minutes) are in the whole suite only."""
    for item in items:
        if CLUSTER_FIXTURES & set(item.fixturenames) or item.get_closest_marker("learning") \
                or item.get_closest_marker("slow"):
            item.add_marker(pytest.mark.cluster)
