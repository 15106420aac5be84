"""rapolicy-ray: asynchronous replay-anchored policy improvement (RAPolicy) on Ray."""

from . import envs  # noqa: F401  (registers the gymnasium envs)

__version__ = "0.1.0"
