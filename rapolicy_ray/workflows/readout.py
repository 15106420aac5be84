"""Fitting a policy's frozen state read-out (``policy/readout.py``) on expert frames of its own seeds, and the
read-outs an encoder directory keeps beside its weights (``readouts/TASK.safetensors``), each with the recipe it
was fitted by: the shipped encoder ships them, so an SFT does not spend minutes gathering 600 expert episodes."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from ..envs import PROPRIO_DIM, TASKS
from ..policy.config import PolicyConfig, PretrainConfig
from ..policy.policy import check_and_load, read_tensors, with_readout
from ..policy.readout import ReadoutEncoder, StateReadout
from .pretrain import KEYPOINT_CHANNELS, SHIPPED_ENCODER, gather_corpus, load_pretrained_encoder

#: Reset seeds of the read-out's expert episodes: apart from the encoder's corpus (100,000+), the held-out probes of
#: benchmarks/encoder_error.py (200,000+ and 300,000+), the demos (0+) and the evaluation seeds.
READOUT_SEED = 400_000
#: Reset seeds of its misaimed episodes (``PolicyConfig.readout_misaim_episodes``).
MISAIM_SEED = READOUT_SEED + 50_000
#: The frames a read-out is fitted on and benchmarks/encoder_error.py's probes score: expert episodes at noise
#: 0 / 0.3 / 0.6, every second frame, fixed here (not the encoder corpus' defaults) so that every encoder is fitted
#: and scored on the same frames (``rapolicy finetune-encoder`` trains on them too).
PROBE_FRAMES = replace(PretrainConfig(), noises=(0.0, 0.3, 0.6), frame_stride=2, near_goal_m=0.0, keypoint_weight=0.0)
#: The tasks whose read-outs ``rapolicy pretrain-encoder`` keeps with the encoder and the package ships; five-task's
#: is fitted at every SFT on the shipped encoder (once on a user's own).
READOUT_TASKS = ("plug-charger", "pick-banana", "stack-blocks", "wipe-whiteboard")


def task_keypoint_columns(base, task: str) -> tuple[int, ...]:
    """Where ``base``'s features carry the keypoint channels of ``task``'s bodies (wrist, then scene x, y): the
    columns whose squares and products the read-out reads."""
    return tuple(base.keypoint_columns([KEYPOINT_CHANNELS[b] for b in TASKS[task].keypoint_bodies]))


def fit_state_readout(encoder: ReadoutEncoder, task: str, config: PolicyConfig, seed: int = READOUT_SEED,
                      log=print) -> dict:
    """Fit ``encoder.readout`` (replaced by one that reads the task's keypoint terms with
    ``config.readout_keypoint_terms``) on ``config.readout_episodes`` expert episodes of ``task`` (noise cycling
    0 / 0.3 / 0.6, every second frame) at ``config.readout_ridge``; returns what it was fitted on and its error on
    those frames (the held-out error is benchmarks/encoder_error.py's to measure)."""
    episodes, keypoint_terms, ridge = config.readout_episodes, config.readout_keypoint_terms, config.readout_ridge
    frames = replace(PROBE_FRAMES, episodes_per_task=episodes, seed=seed)
    parts = [frames]
    if config.readout_misaim_episodes:
        parts.append(replace(frames, episodes_per_task=config.readout_misaim_episodes,
                             seed=seed + MISAIM_SEED - READOUT_SEED, misaim_share=1.0))
    corpora = [gather_corpus(task, f, encoder.config.image_size, task_index=0) for f in parts]
    feats = np.concatenate([encoder.base.encode_arrays(c.wrist, c.scene, c.instructions) for c in corpora])
    targets = np.concatenate([c.targets for c in corpora])
    proprio, state = targets[:, -PROPRIO_DIM:], targets[:, :-PROPRIO_DIM]
    old = encoder.readout
    columns = task_keypoint_columns(encoder.base, task) if keypoint_terms else ()
    encoder.readout = StateReadout(encoder.base.feature_dim, state.shape[1], old.task, old.scale, columns)
    encoder.readout.fit(feats, proprio, state, ridge)
    rmse = float(np.sqrt(((encoder.readout.state(feats, proprio) - state) ** 2).mean()))
    misaimed = config.readout_misaim_episodes
    log(f"state read-out fitted on {len(feats)} frames of {episodes} expert episodes (seeds {seed}+)"
        + (f" and {misaimed} misaimed ones" if misaimed else "") + f": RMS error {rmse:.4f} on them")
    return {"frames": len(feats), "episodes": episodes, "seed": seed, "keypoint_terms": keypoint_terms, "ridge": ridge,
            "misaim_episodes": misaimed, "rmse": rmse}


def readout_recipe(encoder, task: str, config: PolicyConfig) -> dict[str, str] | None:
    """What a read-out of ``task`` is fitted by under ``config``, for an encoder loaded from a directory (its
    weights' checksum included: a rebuilt encoder's read-outs are fitted again); None for one made in memory."""
    sha = getattr(encoder, "sha256", None)
    if sha is None:
        return None
    recipe = {"task": task, "episodes": str(config.readout_episodes), "seed": str(READOUT_SEED),
              "keypoint_terms": str(config.readout_keypoint_terms), "ridge": repr(config.readout_ridge),
              "encoder_sha256": sha}
    if config.readout_misaim_episodes:  # only when used: the read-outs fitted before it keep their recipe
        recipe["misaim_episodes"] = str(config.readout_misaim_episodes)
    return recipe


def readout_path(encoder_dir, task: str) -> Path:
    return Path(encoder_dir) / "readouts" / f"{task}.safetensors"


def save_readout(readout: StateReadout, path: Path, recipe: dict[str, str]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    save_file({k: v.contiguous() for k, v in readout.state_dict().items()}, str(path), metadata=recipe)
    return path


def read_readout(path: Path, base, task: str, scale: float) -> tuple[StateReadout, dict[str, str]]:
    """The read-out kept at ``path`` for ``base``'s features, and the recipe it was fitted by. A corrupt file is
    refused, named, with the command that rebuilds it."""
    hint = (f"delete it, or rebuild the encoder's read-outs with `rapolicy pretrain-encoder --readouts-only "
            f"--out {path.parent.parent}`")
    try:
        with safe_open(str(path), "pt") as f:
            recipe = f.metadata() or {}
        tensors = read_tensors(path)
        readout = StateReadout(base.feature_dim, tensors["weight"].shape[1], task, scale,
                               tuple(tensors["columns"].tolist()))
        check_and_load(readout, tensors, path)
    except (SafetensorError, ValueError, KeyError, OSError, RuntimeError) as e:
        raise ValueError(f"{path} is not a state read-out this encoder can use ({e}); {hint}") from None
    return readout, recipe


def load_readout(encoder: ReadoutEncoder, path: Path, recipe: dict[str, str]) -> bool:
    """Put the read-out kept at ``path`` into ``encoder`` if it was fitted by ``recipe``; False if absent or
    fitted otherwise (``read_readout`` refuses a corrupt one)."""
    if not path.exists():
        return False
    readout, kept = read_readout(path, encoder.base, encoder.readout.task, encoder.readout.scale)
    if kept != recipe:
        return False
    encoder.readout = readout
    return True


def ensure_state_readout(encoder: ReadoutEncoder, task: str, config: PolicyConfig, log=print) -> dict:
    """The read-out its encoder's directory keeps for ``task`` under ``config``'s recipe, else one fitted now
    (and kept there for the next SFT, unless the directory is the package's own)."""
    recipe = readout_recipe(encoder.base, task, config)
    path = None if recipe is None else readout_path(encoder.base.directory, task)
    if path is not None and load_readout(encoder, path, recipe):
        misaimed = f" and {config.readout_misaim_episodes} misaimed" if config.readout_misaim_episodes else ""
        log(f"state read-out: the one {path} keeps ({config.readout_episodes} expert episodes{misaimed}, "
            f"ridge {config.readout_ridge:g})")
        return {"loaded": str(path), **recipe}
    info = fit_state_readout(encoder, task, config, log=log)
    if path is not None and path.parent.parent.resolve() != SHIPPED_ENCODER:
        save_readout(encoder.readout, path, recipe)
    return info


def fit_readouts(encoder_dir, config: PolicyConfig, tasks, log=print) -> list[Path]:
    """Fit and keep in ``encoder_dir`` the read-out of each of ``tasks`` under ``config``'s recipe."""
    base = load_pretrained_encoder(encoder_dir)
    out = []
    for task in tasks:
        encoder = with_readout(base, task, TASKS[task].state_dim, config)
        fit_state_readout(encoder, task, config, log=log)
        out.append(save_readout(encoder.readout, readout_path(encoder_dir, task),
                                readout_recipe(base, task, config)))
        log(f"kept {out[-1]}")
    return out
