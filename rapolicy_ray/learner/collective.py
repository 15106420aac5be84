"""What the learner's workers share: batches as tensors on the device, and the all-reduces between them.

Gradients are averaged explicitly (one flattened all-reduce per step) instead
of wrapping the models in DDP: the critic and actor are called through several
methods (v, q, sample), which DDP's forward hooks would not see. Without a
process group (one worker, a test) every reduce is the identity.
"""

from __future__ import annotations

import numpy as np
import torch


def to_torch(batch: dict[str, np.ndarray], device: torch.device | str | None = None) -> dict[str, torch.Tensor]:
    """A numpy batch as float32 tensors (on ``device``; None or "cpu": no copy beyond the float cast)."""
    out = {}
    for k, v in batch.items():
        t = torch.from_numpy(np.ascontiguousarray(v))
        if device is not None:
            t = t.to(device, non_blocking=True)
        out[k] = t.float() if t.dtype in (torch.float16, torch.float64, torch.bool) else t
    return out


def allreduce_mean_(params: list[torch.nn.Parameter]) -> None:
    """Average gradients over the process group with one flattened all-reduce."""
    import torch.distributed as dist

    grads = [p.grad for p in params if p.grad is not None]
    if not grads or not dist.is_initialized() or dist.get_world_size() == 1:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    dist.all_reduce(flat)
    flat /= dist.get_world_size()
    offset = 0
    for g in grads:
        g.copy_(flat[offset:offset + g.numel()].view_as(g))
        offset += g.numel()


def allreduce_sum(value: float, device: torch.device | str = "cpu") -> float:
    """``value`` summed over the process group (itself without one): for decisions every rank must share.

    ``device`` is the learner's: NCCL reduces CUDA tensors only.
    """
    return float(allreduce_sum_tensor(torch.tensor([float(value)], dtype=torch.float64, device=device)).item())


def allreduce_sum_tensor(t: torch.Tensor) -> torch.Tensor:
    """``t`` summed over the process group (itself without one)."""
    import torch.distributed as dist

    if dist.is_initialized() and dist.get_world_size() > 1:
        dist.all_reduce(t)
    return t


def process_rank() -> int:
    import torch.distributed as dist

    return dist.get_rank() if dist.is_available() and dist.is_initialized() else 0
