"""The actor's weights on their way from the learner to its readers (the robots, the periodic evaluation): float32
as trained, or rounded to bfloat16 and sent as 16-bit words, half the bytes through the host copy, the object
store and the network (``TrainConfig.publish_dtype``; docs/BENCHMARKS.md, "Weights of a VLA's size"). numpy has no
bfloat16: such an array travels as int16 under its name with ``BF16`` appended, and ``decode`` gives the readers
float32 back (bfloat16 is float32's upper half, so the widening is exact)."""

from __future__ import annotations

import numpy as np

#: What a publication may be sent as.
WIRE_DTYPES = ("float32", "bfloat16")
#: Appended to the name of a state entry that holds bfloat16 words.
BF16 = "@bfloat16"


def encode(tensors: dict, dtype: str = "float32") -> dict[str, np.ndarray]:
    """numpy arrays of a torch state dict as sent: on the CPU in float32, views of the live tensors (copy them
    before they change); rounded to bfloat16 on the tensors' device (a GPU's) before the host copy otherwise."""
    import torch

    if dtype not in WIRE_DTYPES:
        raise ValueError(f"publish_dtype {dtype!r}: must be one of {', '.join(WIRE_DTYPES)}")
    out = {}
    for name, t in tensors.items():
        t = t.detach()
        if dtype == "bfloat16" and t.is_floating_point():
            out[name + BF16] = t.to(torch.bfloat16).view(torch.int16).cpu().numpy()
        else:
            out[name] = t.cpu().numpy()
    return out


def decode(state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``state`` as float32 where it was sent as bfloat16 words (new arrays); as it is otherwise. Widened by torch in
    one pass (numpy's shift through uint32 took five times as long at 100M parameters, and the robot waits on it)."""
    if not any(name.endswith(BF16) for name in state):
        return state
    import torch

    out = {}
    for name, t in tensors_of(state).items():
        if name.endswith(BF16):
            out[name[: -len(BF16)]] = t.view(torch.bfloat16).float().numpy()
        else:
            out[name] = state[name]
    return out


def tensors_of(state: dict[str, np.ndarray]) -> dict:
    """torch tensors on a state's numpy arrays, no copy, for a reader that only reads them (``decode``, and
    ``load_state_dict``, which copies into the module's own tensors): the object store's arrays are read-only, and a
    copy of each here would be a second copy of the whole actor per version on the robot."""
    import warnings

    import torch

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
        return {name: torch.from_numpy(np.asarray(a)) for name, a in state.items()}
