"""The SFT pipeline behind ``rapolicy sft``: demos -> frozen encoder -> actor -> evaluation."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from ..core.stages import Stages
from ..data.demos import EPISODE_GLOB, read_demos, read_meta
from ..data.record import record_demos
from ..envs import TASKS, resolve_task
from ..policy.config import Preset
from ..policy.policy import Policy
from ..policy.readout import ReadoutEncoder
from .evaluate import EvalResult, evaluate
from .pretrain import load_pretrained_encoder, pretrain_encoder, shipped_encoder
from .readout import ensure_state_readout
from .sft import demo_dataset, one_step_error, train_sft

#: The stages of run_sft: encoder, demos, SFT, evaluation.
SFT_STAGES = 4

#: Demonstrations per prompt the paper fine-tunes on.
DEFAULT_DEMOS = {"five-task": 30}


def default_demos(task: str) -> int:
    return DEFAULT_DEMOS.get(resolve_task(task), 10)


def ensure_encoder(preset: Preset, encoder_dir, progress: bool = True, log=print, default_dir=None):
    """The frozen encoder: from ``encoder_dir`` (pretrained there first if absent); without one, the encoder
    shipped with the package when the preset asks for its config, else pretrained in ``default_dir``."""
    if preset.policy.encoder.kind == "state":
        return None
    if encoder_dir is None:
        shipped = shipped_encoder(preset.policy.encoder)
        if shipped is not None:
            log(f"using the pretrained encoder shipped with the package ({shipped}; docs/ENCODER.md)")
            return load_pretrained_encoder(shipped)
        if default_dir is None:
            raise ValueError("the preset's encoder is not the one shipped with the package: pass an encoder "
                             "directory (`--encoder DIR`; pretrained there if absent)")
        encoder_dir = default_dir
    d = Path(encoder_dir)
    if (d / "encoder.json").exists():
        encoder = load_pretrained_encoder(d)
        if encoder.config != preset.policy.encoder:
            raise ValueError(f"encoder in {d} was pretrained with {encoder.config}, the preset wants "
                             f"{preset.policy.encoder}; pass another --encoder directory")
        log(f"reusing the pretrained encoder in {d}")
        return encoder
    log(f"pretraining the encoder into {d} (once; every task reuses it)")
    pretrain_encoder(d, preset.policy.encoder, preset.pretrain, progress=progress, log=log)
    return load_pretrained_encoder(d)


def ensure_demos(task: str, n: int, demo_dir, image_size: int | None, noise: float, progress: bool, log=print,
                 clean_labels: bool = False, given: bool = False):
    """The demo directory: its recorded demos, or (not ``given``: the run's own) ``n`` per prompt recorded now.
    A directory the user gave (``--demo-dir``) must hold demos: it is read, never recorded into."""
    d = Path(demo_dir)
    held = len(list(d.glob(EPISODE_GLOB))) if d.is_dir() else 0
    if given and not (d / "meta.json").exists():
        what = (f"holds {held} episode files but no meta.json (an interrupted recording?)" if held else
                "holds no recorded demos" if d.is_dir() else "does not exist")
        raise ValueError(f"--demo-dir {d} {what}: record demos there with `rapolicy demos --task {task} --out DIR` "
                         "(or import some: rapolicy demos import), or drop --demo-dir to record them in the run")
    if held and not (d / "meta.json").exists():
        raise ValueError(f"the run's demo directory {d} holds {held} episode files but no meta.json (an interrupted "
                         "recording): move it away to record the demos again, or pass another --run-dir")
    if (d / "meta.json").exists():
        meta = read_meta(d)
        if meta["task"] != resolve_task(task):
            raise ValueError(f"demos in {d} are of task {meta['task']!r}, not {task!r}")
        if image_size and meta.get("image_size") != image_size:
            raise ValueError(f"demos in {d} have {meta.get('image_size')} px frames, the encoder reads "
                             f"{image_size} px; record new ones with --image-size {image_size}")
        log(f"using the {meta['episodes']} recorded demos in {d}")
        return d
    record_demos(task, n, seed=0, out=d, noise=noise, clean_labels=clean_labels, image_size=image_size,
                 progress=progress)
    return d


def run_sft(task: str, preset: Preset, run_dir, *, demos: int | None = None, encoder_dir=None, demo_dir=None,
            noise: float = 0.0, clean_labels: bool = False, trials: int | None = None, progress: bool = True,
            log=print, stages: Stages | None = None, default_encoder_dir=None, make_env=None) -> tuple[Path, EvalResult]:
    """Record (or reuse) demos, reuse (or pretrain) the encoder, train the actor, save, evaluate.

    The encoder: ``encoder_dir``; else the shipped one if the preset's; else ``default_encoder_dir`` (default:
    beside ``run_dir``). ``make_env(task, policy) -> RobotEnv``: the robot the start is evaluated on (a run's
    ``Builder.env``); None: the simulation. Demos are recorded by the scripted expert in the simulation unless
    ``demo_dir`` holds them (a person's, on the robot)."""
    stages = stages or Stages(log, total=SFT_STAGES)
    task = resolve_task(task)
    run = Path(run_dir)
    probe = TASKS[task]()  # the task's shapes and prompts; nothing is simulated
    chunk_len, state_dim = probe.chunk_len, probe.state_dim
    with stages.stage("frozen encoder (the shipped one, or pretrained once and reused)"):
        encoder = ensure_encoder(preset, encoder_dir, progress, log,
                                 default_dir=default_encoder_dir or run.parent / "encoder")
    image_size = None if encoder is None else preset.policy.encoder.image_size
    n = default_demos(task) if demos is None else demos
    if n < 1:
        raise ValueError(f"demos per prompt must be >= 1, got {n}")
    with stages.stage(f"demonstrations ({n} per prompt)"):
        demo_path = ensure_demos(task, n, demo_dir or run / "demos", image_size, noise, progress, log, clean_labels,
                                 given=demo_dir is not None)
    with stages.stage("SFT of the actor"):
        policy = Policy.build(task, chunk_len, preset.policy, encoder=encoder, state_dim=state_dim,
                              seed=preset.sft.seed)
        if isinstance(policy.encoder, ReadoutEncoder):
            ensure_state_readout(policy.encoder, task, preset.policy, log=log)
        data = demo_dataset(read_demos(demo_path), policy, preset.sft.chunk_stride)
        before = one_step_error(policy, data)
        losses = train_sft(policy, data, preset.sft, progress)
        after = one_step_error(policy, data)
        ckpt = policy.save(run / "policy")
    log(f"SFT on {len(data)} chunks: one-step chunk MSE {before:.4f} -> {after:.4f}; checkpoint {ckpt}")
    trials = (10 if len(probe.prompts) > 1 else 20) if trials is None else trials
    with stages.stage(f"evaluation of the SFT start ({trials} trials per prompt)"):
        result = evaluate(policy, task, trials, progress=progress, make_env=make_env)
    summary = {"task": task, "demos_dir": str(demo_path), "chunks": len(data), "sft": asdict(preset.sft),
               "noise": noise, "clean_labels": clean_labels, "mse_before": before, "mse_after": after, "loss_last": losses[-1] if losses else None,
               "eval": {"trials": result.trials, "successes": result.successes, "rows": result.rows}}
    (run / "sft.json").write_text(json.dumps(summary, indent=2))
    return ckpt, result
