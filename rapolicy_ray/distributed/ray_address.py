"""Check a Ray address before ``ray.init`` joins it.

``ray.init(address="host:port")`` with nobody listening retries for minutes
before it fails (measured here: still waiting after 2 minutes), so a mistyped
``RAY_ADDRESS`` or a stopped cluster would look like a hang. One TCP connect
with a short timeout turns that into a one-line error that says what to do.
"""

from __future__ import annotations

import os
import socket
from urllib.parse import urlsplit

#: Addresses ray.init resolves itself: nothing to probe.
SPECIAL = ("auto", "local")


def split_address(address: str) -> tuple[str, int] | None:
    """(host, port) of a GCS (``host:port``) or Ray Client (``ray://host:port``) address; None for auto/local."""
    address = address.strip()
    if address in SPECIAL:
        return None
    scheme = urlsplit(address).scheme if "://" in address else ""
    if scheme in ("http", "https"):
        raise ConnectionError(f"RAY_ADDRESS={address!r} is a dashboard (job API) address: `ray job submit --address` "
                              "takes it, but a driver joins the cluster at its GCS address (host:6379); inside "
                              "`ray job submit` RAY_ADDRESS is set for you, so unset it here")
    if scheme not in ("", "ray"):
        raise ConnectionError(f"RAY_ADDRESS={address!r}: expected host:port, ray://host:port, auto or local")
    parts = urlsplit(address if scheme else f"//{address}")
    if parts.hostname is None or parts.port is None:
        raise ConnectionError(f"RAY_ADDRESS={address!r}: expected host:port (e.g. 127.0.0.1:6379)")
    return parts.hostname, parts.port


def probe(address: str, timeout_s: float = 3.0) -> None:
    """Raise ConnectionError, with the fix, unless something accepts connections at ``address``."""
    target = split_address(address)
    if target is None:
        return
    try:
        with socket.create_connection(target, timeout=timeout_s):
            pass
    except OSError as e:
        raise ConnectionError(f"no Ray cluster at RAY_ADDRESS={address!r} ({e.strerror or e}): start one with "
                              "`ray start --head`, fix the address, or unset RAY_ADDRESS to run on a local Ray") from e


def probe_environment() -> None:
    """``probe`` the ``RAY_ADDRESS`` of this process, if one is set (a job joins it; nothing else is probed)."""
    address = os.environ.get("RAY_ADDRESS")
    if address:
        probe(address)
