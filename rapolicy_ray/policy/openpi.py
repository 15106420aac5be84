"""A policy served by openpi (pi0, pi0.5) behind its websocket protocol, as a policy of this framework.

The wire format, as openpi's ``openpi_client`` speaks it (``msgpack_numpy.py``, ``websocket_client_policy.py``;
docs/INTEROP.md): on connect the server sends one binary frame, its metadata, msgpack-packed; each request is
one binary frame, the observation dict packed, answered by one binary frame holding ``{"actions": (T, A),
...}``; a text frame instead is the server's error (its traceback). numpy arrays travel as maps
``{b"__ndarray__": True, b"data": raw bytes, b"dtype": dtype.str, b"shape": shape}``.

``OpenPIConfig`` maps a task's observation onto the server's keys (openpi's LIBERO and DROID examples are
presets) and the server's action chunk onto the task's: the first ``chunk_len`` rows, the first 5 dimensions,
clipped to [-1, 1]. ``OpenPIPolicy`` has ``act`` (evaluation, the rollout's behaviour policy when
recording), not ``encode``/``sample``: its weights are on the server, so it cannot be the policy RAPolicy
trains. A lab that wants to improve its VLA here implements the ``VLAPolicy`` seam around a local copy
(docs/POLICY.md).
"""

from __future__ import annotations

from contextlib import ExitStack
from dataclasses import dataclass

import msgpack
import numpy as np
from PIL import Image

ACTION_DIM = 5


class PolicyServerError(ConnectionError):
    """The server answered with an error (its traceback's last line), or not at all."""


def _encode(obj):
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "VOc":
            raise ValueError(f"openpi cannot carry arrays of dtype {obj.dtype}")
        return {b"__ndarray__": True, b"data": obj.tobytes(), b"dtype": obj.dtype.str, b"shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def _decode(obj):
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=tuple(obj[b"shape"]))
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


def pack(obj) -> bytes:
    """``obj`` (dicts, lists, numpy arrays) as openpi's msgpack frame."""
    return msgpack.packb(obj, default=_encode, use_bin_type=True)


def unpack(data: bytes):
    return msgpack.unpackb(data, object_hook=_decode, raw=False, strict_map_key=False)


@dataclass(frozen=True)
class OpenPIConfig:
    """How a task's observation becomes the server's request, and its answer our chunk."""

    #: Request key of the scene camera.
    scene_key: str = "observation/image"
    #: Request key of the wrist camera.
    wrist_key: str = "observation/wrist_image"
    #: Request key of the proprioception (this robot's 11 values).
    state_key: str = "observation/state"
    #: Request key of the instruction.
    prompt_key: str = "prompt"
    #: Side of the square images the server expects (openpi's examples: 224).
    image_size: int = 224
    #: Side our cameras render at before resizing.
    camera_size: int = 96
    #: Seconds to connect, and to wait for each answer.
    timeout_s: float = 10.0


#: openpi's example keys: LIBERO (the default) and DROID.
OPENPI_PRESETS = {
    "libero": OpenPIConfig(),
    "droid": OpenPIConfig(scene_key="observation/exterior_image_1_left", wrist_key="observation/wrist_image_left",
                          state_key="observation/joint_position"),
}


class OpenPIPolicy:
    """A remote policy: ``act(obs, z)`` sends the observation, returns the task's (H, A) chunk (z unused)."""

    actor = None  # nothing local to train

    def __init__(self, address: str, chunk_len: int, config: OpenPIConfig | None = None):
        from websockets.sync.client import connect

        self.config = config or OpenPIConfig()
        self.chunk_len, self.action_dim, self.camera_size = chunk_len, ACTION_DIM, self.config.camera_size
        self.uri = address if address.startswith(("ws://", "wss://")) else f"ws://{address}"
        try:
            # The connection lives as long as the policy (closed by close()): an ExitStack holds its context.
            self._stack = ExitStack()
            self.ws = self._stack.enter_context(connect(self.uri, open_timeout=self.config.timeout_s, max_size=None,
                                                        compression=None))
            self.metadata = self._receive("the metadata frame on connect")
        except Exception as e:  # refused, timed out, or not a websocket server (websockets' InvalidHandshake)
            if isinstance(e, PolicyServerError):
                raise
            raise ConnectionError(f"no openpi policy server at {self.uri} ({e}); start one (openpi's "
                                  "scripts/serve_policy.py) or check --openpi HOST:PORT") from e

    def _receive(self, what: str):
        try:
            frame = self.ws.recv(timeout=self.config.timeout_s)
        except TimeoutError as e:
            raise ConnectionError(f"openpi server {self.uri} sent nothing for {self.config.timeout_s} s "
                                  f"(waiting for {what})") from e
        except Exception as e:  # the connection closed: websockets' ConnectionClosed family
            raise ConnectionError(f"openpi server {self.uri} closed the connection ({e})") from e
        if isinstance(frame, str):  # openpi's servers answer an exception with its traceback as text
            last = frame.strip().splitlines()[-1] if frame.strip() else "(empty)"
            raise PolicyServerError(f"openpi server {self.uri} failed: {last}")
        return unpack(frame)

    def request(self, obs: dict) -> dict:
        """The server's request for one observation of a task (images resized, the proprio as state)."""
        c = self.config
        size = (c.image_size, c.image_size)
        resized = {k: np.asarray(Image.fromarray(obs[src]).resize(size, Image.BILINEAR), np.uint8)
                   for k, src in ((c.scene_key, "scene_rgb"), (c.wrist_key, "wrist_rgb"))}
        return {**resized, c.state_key: np.asarray(obs["proprio"], np.float32), c.prompt_key: obs["instruction"]}

    def infer(self, obs: dict) -> dict:
        self.ws.send(pack(self.request(obs)))
        return self._receive("the answer to an observation")

    def act(self, obs: dict, z: np.ndarray | None = None, steps: int | None = None) -> np.ndarray:
        actions = np.asarray(self.infer(obs).get("actions", np.zeros((0, 0))), np.float32)
        if actions.ndim != 2 or actions.shape[0] < self.chunk_len or actions.shape[1] < ACTION_DIM:
            raise ValueError(f"openpi server {self.uri} returned actions of shape {actions.shape}; this task needs "
                             f"at least ({self.chunk_len}, {ACTION_DIM}): serve a policy with that chunk and action "
                             "size, or map its output")
        return np.clip(actions[: self.chunk_len, :ACTION_DIM], -1.0, 1.0)

    def encode(self, observations):
        raise TypeError("an openpi-served policy cannot be trained here (its weights are remote): evaluate or "
                        "record with it, and wrap a local copy in the VLAPolicy interface to train (docs/POLICY.md)")

    sample = encode

    def close(self) -> None:
        self._stack.close()

    def __enter__(self) -> "OpenPIPolicy":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ServedCorrections:
    """An operator's expert whose actions come from a served policy: wraps the scripted expert, which still
    says when a take-over is due (risk, progress, hand-back); ``act`` plays the served policy's chunk for the
    current observation, asked anew at each take-over and when a chunk runs out."""

    def __init__(self, expert, policy: OpenPIPolicy, env):
        self._expert, self._policy, self._env = expert, policy, env
        self._queue: list[np.ndarray] = []

    def __getattr__(self, name):
        return getattr(self._expert, name)

    def resync(self) -> None:
        self._expert.resync()
        self._queue = []

    def reset(self, seed=None) -> None:
        self._expert.reset(seed)
        self._queue = []

    def act(self) -> np.ndarray:
        if not self._queue:
            obs = self._env.observe()
            if "wrist_rgb" not in obs:
                raise ValueError("corrections from a served policy need the cameras: run with a vision policy "
                                 "preset (the robot renders then), or drop operator.corrections_from")
            self._queue = list(self._policy.act(obs))
        return self._queue.pop(0)

