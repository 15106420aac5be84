"""Fitting a policy's frozen state read-out (``policy/readout.py``) on expert frames of its own seeds."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..envs import PROPRIO_DIM, TASKS
from ..policy.config import PretrainConfig
from ..policy.readout import ReadoutEncoder, StateReadout
from .pretrain import KEYPOINT_CHANNELS, gather_corpus

#: Reset seeds of the read-out's expert episodes: apart from the encoder's corpus (100,000+), the held-out probes of
#: benchmarks/encoder_error.py (200,000+ and 300,000+), the demos (0+) and the evaluation seeds.
READOUT_SEED = 400_000


def fit_state_readout(encoder: ReadoutEncoder, task: str, episodes: int, keypoint_terms: bool = False,
                      seed: int = READOUT_SEED, log=print) -> dict:
    """Fit ``encoder.readout`` (replaced by one that reads the task's keypoint terms with ``keypoint_terms``) on
    ``episodes`` expert episodes of ``task`` (noise cycling 0 / 0.3 / 0.6, every second frame); returns what it was fitted on and its error on those frames (the
    held-out error is benchmarks/encoder_error.py's to measure)."""
    frames = replace(PretrainConfig(), episodes_per_task=episodes, seed=seed, noises=(0.0, 0.3, 0.6),
                     frame_stride=2, near_goal_m=0.0, keypoint_weight=0.0)
    corpus = gather_corpus(task, frames, encoder.config.image_size, task_index=0)
    feats = encoder.base.encode_arrays(corpus.wrist, corpus.scene, corpus.instructions)
    proprio, state = corpus.targets[:, -PROPRIO_DIM:], corpus.targets[:, :-PROPRIO_DIM]
    old = encoder.readout
    columns = tuple(encoder.base.keypoint_columns([KEYPOINT_CHANNELS[b] for b in TASKS[task].keypoint_bodies])
                    ) if keypoint_terms else ()
    encoder.readout = StateReadout(encoder.base.feature_dim, state.shape[1], old.task, old.scale, columns)
    encoder.readout.fit(feats, proprio, state)
    rmse = float(np.sqrt(((encoder.readout.state(feats, proprio) - state) ** 2).mean()))
    log(f"state read-out fitted on {len(feats)} frames of {episodes} expert episodes (seeds {seed}+): "
        f"RMS error {rmse:.4f} on them")
    return {"frames": len(feats), "episodes": episodes, "seed": seed, "keypoint_terms": keypoint_terms, "rmse": rmse}
