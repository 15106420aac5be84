"""The state preset's frozen encoder: the privileged state, and optionally its goal-relative geometry.

A camera on the wrist shows a VLM where the charger is against the socket directly, and at contact a millimetre
is many pixels; absolute poses leave the subtraction to the actor, at a scale set by where the objects start
(a 1 mm offset is 0.01 of the demos' spread). With ``EncoderConfig.relative_scale`` set, the features append each
task's relative positions (m), its relative headings (sin, cos of the difference), and tanh(position / scale),
which resolves millimetres near contact and saturates far away (notebook §16: the 10-demo plug-charger SFT start
from 11/50 to 39/50 at 5 mm). The map is fixed, like the vision encoder once pretrained: no parameters.

Indices are into the task's privileged state (``Task.privileged_state``, laid out by ``Task.pose_features``:
x, y, z, sin yaw, cos yaw, tilt per object); ``HAND`` is the TCP (proprio 0:3, its heading at proprio 3:5).
``tests/test_state_features.py`` checks every task's layout against the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: The hand (the TCP of the proprio vector) as an end of a relation.
HAND = -1


@dataclass(frozen=True)
class Geometry:
    """A task's goal-relative geometry: position pairs (a, b, dims) give v_b - v_a; heading pairs (a, b), each the
    index of a yaw stored as (sin, cos), give sin and cos of yaw_b - yaw_a."""

    positions: tuple[tuple[int, int, int], ...]
    headings: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class PromptGeometry:
    """One geometry per prompt, all of one shape, read by the prompt's one-hot in the state (at ``onehot``): the
    relations of the objects the prompt names, as a language-conditioned model attends to them."""

    prompts: tuple[Geometry, ...]
    onehot: int


def _prompt_geometry(named: tuple[tuple[int, int], ...], onehot: int, unheaded: int) -> PromptGeometry:
    """Per prompt (object, target): hand -> object, object -> target, and the object's heading against the
    hand's and the target's (the target at ``unheaded``, stored without a heading, is given the object's own: a
    constant)."""
    return PromptGeometry(tuple(
        Geometry(((HAND, o, 3), (o, t, 3)), ((HAND, o + 3), (o + 3, o + 3 if t == unheaded else t + 3)))
        for o, t in named), onehot)


GEOMETRY: dict[str, Geometry] = {
    # charger at 0 (heading at 3), socket xy at 6 (heading at 8): hand -> charger, charger -> socket, headings.
    "plug-charger": Geometry(((HAND, 0, 3), (0, 6, 2)), ((3, 8),)),
    # banana at 0, basket at 6: hand -> banana, banana -> basket, the banana's heading against the hand's.
    "pick-banana": Geometry(((HAND, 0, 3), (0, 6, 3)), ((HAND, 3),)),
    # yellow at 0, green at 6 (headings at 3, 9): hand -> each block, yellow -> green, their headings.
    "stack-blocks": Geometry(((HAND, 0, 3), (HAND, 6, 3), (0, 6, 3)), ((3, 9),)),
    # eraser at 0, board at 6 (the marks stay absolute): hand -> eraser, eraser -> board.
    "wipe-whiteboard": Geometry(((HAND, 0, 3), (0, 6, 3))),
    # lemon, yellow, green at 0, 6, 12, basket (x, y, z) at 18, the prompt's one-hot at 21: the named object's
    # relations (lemon, yellow, green -> basket; yellow -> green; green -> yellow). Every object's relations at
    # once made the start worse (notebook §13: 2/50 against 8/50): most of them are about objects the prompt does
    # not name.
    "five-task": _prompt_geometry(((0, 18), (6, 18), (12, 18), (6, 12), (12, 6)), onehot=21, unheaded=18),
}


def geometry_of(task: str) -> Geometry | PromptGeometry:
    if task not in GEOMETRY:
        raise ValueError(f"no goal-relative geometry is defined for task {task!r} (known: {sorted(GEOMETRY)}); "
                         "add it to rapolicy_ray/policy/state_features.py or set EncoderConfig.relative_scale=None")
    return GEOMETRY[task]


def _position(state: np.ndarray, proprio: np.ndarray, i: int, dims: int) -> np.ndarray:
    return proprio[..., 0:dims] if i == HAND else state[..., i:i + dims]


def _heading(state: np.ndarray, proprio: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    v = proprio[..., 3:5] if i == HAND else state[..., i:i + 2]
    return v[..., 0], v[..., 1]


def relative_geometry(geometry: Geometry | PromptGeometry, state: np.ndarray,
                      proprio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(positions (..., P) in metres, headings (..., 2K) as sin, cos) of a batch of states and proprio."""
    if isinstance(geometry, PromptGeometry):  # each prompt's relations, weighted by the one-hot: the named ones
        hot = state[..., geometry.onehot:geometry.onehot + len(geometry.prompts)]
        each = [relative_geometry(g, state, proprio) for g in geometry.prompts]
        return tuple(sum(hot[..., k:k + 1] * rel[j] for k, rel in enumerate(each)) for j in (0, 1))
    pos = [_position(state, proprio, b, d) - _position(state, proprio, a, d) for a, b, d in geometry.positions]
    ang = []
    for a, b in geometry.headings:
        (sa, ca), (sb, cb) = _heading(state, proprio, a), _heading(state, proprio, b)
        ang += [sb * ca - cb * sa, cb * ca + sb * sa]  # sin, cos of yaw_b - yaw_a
    empty = state[..., :0]
    return (np.concatenate(pos, -1) if pos else empty), (np.stack(ang, -1) if ang else empty)


def hand_frame_positions(task: str, state: np.ndarray, proprio: np.ndarray) -> np.ndarray:
    """The task's goal-relative positions (``GEOMETRY``: hand -> object, object -> goal), each one's xy turned into
    the hand's heading: what a wrist camera sees, in its own frame. A world-frame offset is that turned by the
    hand's yaw (over -52..49 deg in the plug-charger corpus): not linear in the wrist view and the proprio, so a
    linear readout of a wrist camera cannot give it (notebook §1.2 (h)). (..., P), metres."""
    geometry = geometry_of(task)
    state, proprio = np.asarray(state, np.float32), np.asarray(proprio, np.float32)
    pos, _ = relative_geometry(geometry, state, proprio)
    pairs = (geometry.prompts[0] if isinstance(geometry, PromptGeometry) else geometry).positions
    s, c = proprio[..., 3:4], proprio[..., 4:5]  # sin, cos of the hand's yaw
    out, i = [], 0
    for *_, dims in pairs:
        v = pos[..., i:i + dims]
        out += [c * v[..., 0:1] + s * v[..., 1:2], -s * v[..., 0:1] + c * v[..., 1:2], v[..., 2:dims]]
        i += dims
    return np.concatenate(out, -1).astype(np.float32)


def state_features(task: str, relative_scale: float | None, state: np.ndarray, proprio: np.ndarray) -> np.ndarray:
    """The state preset's features: the state, then (with a scale) relative positions, headings, tanh(pos/scale)."""
    state = np.asarray(state, np.float32)
    if relative_scale is None:
        return state
    pos, ang = relative_geometry(geometry_of(task), state, np.asarray(proprio, np.float32))
    return np.concatenate([state, pos, ang, np.tanh(pos / relative_scale)], -1).astype(np.float32)


def feature_dim(task: str, relative_scale: float | None, state_dim: int, proprio_dim: int) -> int:
    return state_features(task, relative_scale, np.zeros((1, state_dim)), np.zeros((1, proprio_dim))).shape[1]
