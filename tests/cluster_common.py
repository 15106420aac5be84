"""Shared by the offline checks of cluster/ (tests/test_cluster_aws.py, tests/test_cluster_kuberay.py)."""

from __future__ import annotations

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
AWS = ROOT / "cluster" / "aws-ray-cluster.yaml"
RAYCLUSTER = ROOT / "cluster" / "kuberay" / "raycluster.yaml"
RAYJOB = ROOT / "cluster" / "kuberay" / "rayjob.yaml"
DASHBOARD_PORT = 8265
LOOPBACK = {"127.0.0.1", "localhost"}


def load(path: Path):
    return yaml.safe_load(path.read_text())


def readme_egl_packages() -> list[str]:
    """The apt packages README.md's set-up installs for headless EGL rendering."""
    m = re.search(r"sudo apt-get install ([a-z0-9 .+-]+)", (ROOT / "README.md").read_text())
    assert m, "README.md no longer lists the EGL packages"
    return m.group(1).split()


# -- sizes ---------------------------------------------------------------------------------

_K8S_UNITS = {"": 1, "m": 1e-3, "k": 1e3, "M": 1e6, "G": 1e9, "T": 1e12, "P": 1e15, "E": 1e18,
              "Ki": 2**10, "Mi": 2**20, "Gi": 2**30, "Ti": 2**40, "Pi": 2**50, "Ei": 2**60}


def quantity(value) -> float:
    """A Kubernetes quantity ("500m", "16Gi", 4) as a number; ValueError when malformed."""
    m = re.fullmatch(r"([0-9]+(?:\.[0-9]+)?)([A-Za-z]*)", str(value).strip())
    if not m or m.group(2) not in _K8S_UNITS:
        raise ValueError(f"not a Kubernetes quantity: {value!r}")
    return float(m.group(1)) * _K8S_UNITS[m.group(2)]


def docker_bytes(value: str) -> int:
    """A docker size ("4g", "512m"): binary units."""
    m = re.fullmatch(r"([0-9]+)([bkmg]?)", value.strip().strip("'\"").lower())
    assert m, f"not a docker size: {value!r}"
    return int(m.group(1)) * 1024 ** "bkmg".index(m.group(2) or "b")
