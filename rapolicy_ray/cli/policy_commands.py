"""``demos``, ``render``, ``pretrain-encoder``, ``finetune-encoder``, ``sft``, ``eval``: everything before the online
phase."""

from __future__ import annotations

import dataclasses

from ..policy.config import PRESETS
from ..core.numbers import count, image_size, non_negative, positive, seed
from ..core.paths import check_directory


def _demos(args) -> None:
    from ..data.record import record_demos

    missing = [flag for flag, value in (("--task", args.task), ("--out", args.out)) if value is None]
    if missing:
        raise ValueError(f"recording demos needs {' and '.join(missing)} (or: rapolicy demos export|import ...)")
    check_directory(args.out, "--out")
    if args.openpi is not None:
        _record_served(args)
        return
    s = record_demos(args.task, args.n, args.seed, args.out, noise=args.noise, clean_labels=args.clean_labels,
                     image_size=None if args.no_images else args.image_size, progress=not args.quiet)
    print(f"recorded {s.episodes} successful {s.task} episodes in {s.attempts} attempts -> {s.out}")


def _record_served(args) -> None:
    from ..data.record import record_policy_episodes
    from ..envs import TASKS, resolve_task
    from ..experts.operator import OperatorConfig
    from ..policy.openpi import OPENPI_PRESETS, OpenPIPolicy

    task = resolve_task(args.task)
    with OpenPIPolicy(args.openpi, TASKS[task]().chunk_len, OPENPI_PRESETS[args.openpi_keys]) as policy:
        s = record_policy_episodes(task, policy, args.n, args.seed, args.out, progress=not args.quiet,
                                   operator_config=OperatorConfig() if args.with_operator else None)
    print(f"recorded {s.episodes} {s.task} episodes acted by the served policy -> {s.out}")


def _demos_export(args) -> None:
    from ..data.lerobot_export import export_lerobot

    s = export_lerobot(args.demos, args.out)
    print(f"exported {s['episodes']} episodes ({s['frames']} frames, {s['tasks']} tasks) as LeRobotDataset v3.0 "
          f"-> {s['out']}")


def _demos_import(args) -> None:
    from ..data.lerobot_import import import_lerobot

    s = import_lerobot(args.dataset, args.out, args.task)
    print(f"imported {s['episodes']} episodes ({s['frames']} frames) of {args.task} -> {s['out']} "
          f"(SFT: rapolicy sft --task {args.task} --demo-dir {s['out']})")


def _render(args) -> None:
    from ..analysis.render import render_tasks

    for path in render_tasks(args.task, args.out, size=args.size, seed=args.seed, gif=not args.no_gif):
        print(path)


def _pretrain(args) -> None:
    from ..policy.config import preset
    from ..workflows.pretrain import pretrain_encoder
    from ..workflows.readout import READOUT_TASKS, fit_readouts

    p = preset(args.preset)
    if p.policy.encoder.kind == "state":
        raise ValueError(f"preset {args.preset!r} uses the state encoder: there is nothing to pretrain")
    if not args.readouts_only:
        pretrain_encoder(args.out, p.policy.encoder, p.pretrain, progress=not args.quiet)
    if p.policy.state_readout is not None:  # the preset's read-out of each task, kept beside the weights
        fit_readouts(args.out, p.policy, READOUT_TASKS)


def _finetune_encoder(args) -> None:
    from ..workflows.finetune_encoder import FinetuneConfig, finetune_encoder

    # The flags given; the rest are FinetuneConfig's defaults (the parser holds none: it imports no torch).
    given = {f.name: getattr(args, f.name) for f in dataclasses.fields(FinetuneConfig)
             if getattr(args, f.name, None) is not None}
    finetune_encoder(args.task, args.out, FinetuneConfig(**given), progress=not args.quiet)


def _sft(args) -> None:
    from ..config.overrides import apply_overrides
    from ..policy.config import preset
    from ..workflows.workflow import run_sft

    run_dir = check_directory(args.run_dir or f"runs/sft-{args.preset}/{args.task}", "--run-dir")
    chosen = preset(args.preset)
    if args.steps is not None:  # more data wants more steps (the five-task start: notebook §13)
        chosen = dataclasses.replace(chosen, sft=dataclasses.replace(chosen.sft, steps=args.steps))
    if args.seed is not None:  # the actor's initialisation and batch order; the demos keep their own reset seeds
        chosen = dataclasses.replace(chosen, sft=dataclasses.replace(chosen.sft, seed=args.seed))
    chosen = apply_overrides(chosen, args.set)  # the preset's fields, as `train --set` edits a TrainConfig's
    ckpt, result = run_sft(args.task, chosen, run_dir, demos=args.demos, encoder_dir=args.encoder,
                           demo_dir=args.demo_dir, noise=args.noise, clean_labels=args.clean_labels,
                           trials=args.trials, progress=not args.quiet)
    print(result.table())
    print(f"checkpoint: {ckpt}")


def _eval(args) -> None:
    from ..config.builder import Builder, Factories
    from ..config.train_config import TrainConfig
    from ..envs import resolve_task
    from ..workflows.evaluate import EVAL_SEED, evaluate

    task = resolve_task(args.task)
    build = Builder(TrainConfig(factories=Factories(env=args.env, policy=args.policy_class).check()))
    if (args.checkpoint is None) == (args.openpi is None):
        raise ValueError("pass either --checkpoint DIR (a policy here) or --openpi HOST:PORT (a served one)")
    if args.openpi is not None:
        from ..envs import TASKS
        from ..policy.openpi import OPENPI_PRESETS, OpenPIPolicy

        policy = OpenPIPolicy(args.openpi, TASKS[task]().chunk_len, OPENPI_PRESETS[args.openpi_keys])
    else:
        policy = build.policy(args.checkpoint, task=task)
    seed = EVAL_SEED if args.seed is None else args.seed
    try:
        print(evaluate(policy, task, args.trials, seed=seed, steps=args.flow_steps, progress=not args.quiet,
                       make_env=build.env).table())
    finally:
        getattr(policy, "close", lambda: None)()  # a served policy's connection


def add_policy_commands(sub) -> None:
    """demos, render, pretrain-encoder, finetune-encoder, sft, eval: everything before the online phase."""
    d = sub.add_parser("demos", help="record scripted-expert demonstrations as Arrow files; export or import "
                                     "them as a LeRobotDataset (demos export|import)")
    d.add_argument("--task", help="plug-charger, pick-banana, stack-blocks, wipe-whiteboard, five-task")
    d.add_argument("--n", type=count, default=10, help="successful episodes per prompt (five-task: per prompt)")
    d.add_argument("--seed", type=seed, default=0, help="reset seed of the first episode; episode k uses seed+k")
    d.add_argument("--out", help="empty directory to write meta.json and episode_*.arrow into")
    d.add_argument("--noise", type=non_negative, default=0.0, help="expert action noise std (normalised units)")
    d.add_argument("--clean-labels", action="store_true",
                   help="with --noise: execute the noisy action, record the expert's own (DART; the notebook §13)")
    d.add_argument("--image-size", type=image_size, default=96, help="camera image side (px)")
    d.add_argument("--no-images", action="store_true", help="record proprio/state/actions only")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.add_argument("--openpi", default=None, metavar="HOST:PORT",
                   help="act with a policy served by openpi instead of the scripted expert (every episode kept)")
    d.add_argument("--openpi-keys", choices=["libero", "droid"], default="libero",
                   help="the served policy's observation keys")
    d.add_argument("--with-operator", action="store_true",
                   help="with --openpi: the simulated operator may take over; its steps are marked")
    d.set_defaults(func=_demos)
    formats = d.add_subparsers(dest="demos_action", metavar="{export,import}")
    e = formats.add_parser("export", help="a demo directory as a LeRobotDataset v3.0 (docs/INTEROP.md)")
    e.add_argument("--format", choices=["lerobot"], required=True, help="the dataset format written")
    e.add_argument("--demos", required=True, help="the demo directory (rapolicy demos --out, or a run's demos)")
    e.add_argument("--out", required=True, help="the dataset root to create (must not exist or be empty)")
    e.set_defaults(func=_demos_export)
    i = formats.add_parser("import", help="a LeRobotDataset v3.0 as a demo directory (SFT reads it: --demo-dir)")
    i.add_argument("--dataset", required=True, help="the LeRobotDataset root (meta/info.json inside)")
    i.add_argument("--task", required=True, help="the task whose action, state and prompts it must match")
    i.add_argument("--out", required=True, help="the demo directory to create (must not exist or be empty)")
    i.set_defaults(func=_demos_import)

    r = sub.add_parser("render", help="write a PNG of both cameras per task and a GIF of an expert episode")
    r.add_argument("--task", default="all", help="a task name or 'all'")
    r.add_argument("--out", required=True, help="directory for the images")
    r.add_argument("--size", type=image_size, default=256, help="image side (px)")
    r.add_argument("--seed", type=seed, default=0, help="reset seed")
    r.add_argument("--no-gif", action="store_true", help="skip the expert-episode GIFs")
    r.set_defaults(func=_render)

    e = sub.add_parser("pretrain-encoder", help="pretrain the frozen vision encoder on frames of all five scenes")
    e.add_argument("--preset", default="default", help=f"one of {', '.join(PRESETS)}")
    e.add_argument("--out", required=True, help="directory for encoder.json + encoder.safetensors")
    e.add_argument("--readouts-only", action="store_true",
                   help="keep the encoder in --out; fit only the preset's state read-outs beside it")
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    e.set_defaults(func=_pretrain)
    _add_finetune_encoder(sub)

    s = sub.add_parser("sft", help="fine-tune the actor on demonstrations, save, evaluate")
    s.add_argument("--task", required=True, help="the task to fine-tune on")
    s.add_argument("--demos", type=count, default=None, help="demos per prompt (default 10; five-task 30)")
    s.add_argument("--preset", default="default", help=f"one of {', '.join(PRESETS)}")
    s.add_argument("--run-dir", default=None, help="where demos, checkpoint and sft.json go")
    s.add_argument("--encoder", default=None, help="pretrained encoder directory, made if absent "
                   "(default: the one shipped with the package, docs/ENCODER.md)")
    s.add_argument("--demo-dir", default=None, help="recorded demos to use instead of recording new ones")
    s.add_argument("--noise", type=non_negative, default=0.0, help="expert noise when recording the demos")
    s.add_argument("--clean-labels", action="store_true",
                   help="with --noise: execute the noisy action, record the expert's own (DART; the notebook §13)")
    s.add_argument("--steps", type=count, default=None, help="SFT gradient steps (default: the preset's)")
    s.add_argument("--trials", type=count, default=None, help="evaluation trials per prompt (20; five-task 10)")
    s.add_argument("--seed", type=seed, default=None, help="SFT seed: the actor's initialisation and batch order "
                   "(default: the preset's, 0); the demos keep reset seeds 0, 1, ...")
    s.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field of the preset, e.g. --set policy.actor.hidden=256 --set sft.lr=1e-3")
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=_sft)

    v = sub.add_parser("eval", help="evaluate a checkpoint: seeded trials, no exploration noise")
    v.add_argument("--checkpoint", help="policy checkpoint directory")
    v.add_argument("--openpi", default=None, metavar="HOST:PORT",
                   help="evaluate a policy served by openpi's websocket server instead (docs/INTEROP.md)")
    v.add_argument("--openpi-keys", choices=["libero", "droid"], default="libero",
                   help="the served policy's observation keys (openpi's examples)")
    v.add_argument("--task", required=True, help="the task to evaluate on")
    v.add_argument("--trials", type=count, default=20, help="trials per prompt")
    v.add_argument("--seed", type=seed, default=None, help="reset seed of the first trial; trial k uses seed+k "
                   "(default: the project's evaluation seeds, 1000000..., unseen by demos and training)")
    v.add_argument("--flow-steps", type=count, default=None, help="Euler steps (default: the actor's)")
    v.add_argument("--env", default="rapolicy_ray.envs:make_env", help="MODULE:FACTORY of the robot (default: the sim)")
    v.add_argument("--policy-class", default="rapolicy_ray.policy.policy:Policy",
                   help="MODULE:CLASS whose load(directory, task) reads the checkpoint (docs/POLICY.md)")
    v.add_argument("--quiet", action="store_true", help="no progress bars")
    v.set_defaults(func=_eval)


def _add_finetune_encoder(sub) -> None:
    """finetune-encoder: the shipped encoder's CNNs trained further on one task's frames (docs/ENCODER.md). The
    defaults are FinetuneConfig's, named in the help: the parser does not import the workflow (torch)."""
    f = sub.add_parser("finetune-encoder", help="fine-tune the shipped encoder's CNNs on one task's expert frames "
                                                "(and a vision policy's own); saved with its read-out for --encoder")
    f.add_argument("--task", required=True, help="the task whose frames it is trained on and whose read-out it keeps")
    f.add_argument("--out", required=True, help="directory for the encoder and its readouts/TASK.safetensors")
    f.add_argument("--episodes", type=count, default=None,
                   help="expert episodes from seed 400000: the training frames and the read-out's (default 600)")
    f.add_argument("--steps", type=count, default=None,
                   help="gradient steps, the best held-out check's kept (default 3000)")
    f.add_argument("--lr", type=positive, default=None, help="AdamW learning rate, cosine to 0 (default 3e-4)")
    f.add_argument("--batch", type=count, default=None, help="frames per step (default 64)")
    f.add_argument("--seed", type=seed, default=None, help="the heads' initialisation, batches and jitter (default 0)")
    f.add_argument("--policy-dir", default=None,
                   help="also train on the frames of this vision policy's own decisions (a checkpoint of --task)")
    f.add_argument("--policy-trials", type=count, default=None, help="its episodes (default 50)")
    f.add_argument("--policy-seed", type=seed, default=None, help="reset seed of its first episode (default 500000)")
    f.add_argument("--policy-weight", type=count, default=None,
                   help="times its frames repeat in the training frames (default 3)")
    f.add_argument("--quiet", action="store_true", help="no progress bars")
    f.set_defaults(func=_finetune_encoder)
