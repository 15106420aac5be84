"""The ``rapolicy`` command line. Subcommands grow with the framework."""

from __future__ import annotations

import argparse
import sys

USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, KeyError)


def _demos(args) -> None:
    from .data.record import record_demos

    s = record_demos(args.task, args.n, args.seed, args.out, noise=args.noise,
                     image_size=None if args.no_images else args.image_size, progress=not args.quiet)
    print(f"recorded {s.episodes} successful {s.task} episodes in {s.attempts} attempts -> {s.out}")


def _render(args) -> None:
    from .render import render_tasks

    for path in render_tasks(args.task, args.out, size=args.size, seed=args.seed, gif=not args.no_gif):
        print(path)


def _pretrain(args) -> None:
    from .policy.config import preset
    from .policy.pretrain import pretrain_encoder

    p = preset(args.preset)
    if p.policy.encoder.kind == "state":
        raise ValueError(f"preset {args.preset!r} uses the state encoder: there is nothing to pretrain")
    pretrain_encoder(args.out, p.policy.encoder, p.pretrain, progress=not args.quiet)


def _sft(args) -> None:
    from .policy.config import preset
    from .policy.workflow import run_sft

    run_dir = args.run_dir or f"runs/sft-{args.preset}/{args.task}"
    ckpt, result = run_sft(args.task, preset(args.preset), run_dir, demos=args.demos, encoder_dir=args.encoder,
                           demo_dir=args.demo_dir, noise=args.noise, trials=args.trials, progress=not args.quiet)
    print(result.table())
    print(f"checkpoint: {ckpt}")


def _eval(args) -> None:
    from .envs import resolve_task
    from .policy.evaluate import evaluate
    from .policy.policy import Policy

    task = resolve_task(args.task)
    policy = Policy.load(args.checkpoint, task=task)
    print(evaluate(policy, task, args.trials, steps=args.flow_steps, progress=not args.quiet).table())


def train_config_from_args(args):
    """The TrainConfig a ``train`` command line asks for (shared with jobs/train.py)."""
    from .train_config import Budget, train_preset

    cfg = train_preset(args.preset).replace(task=args.task)
    b = cfg.budget
    if args.budget_minutes is not None or args.robot_minutes is not None or args.groups is not None:
        b = Budget(online_minutes=args.budget_minutes if args.budget_minutes is not None else b.online_minutes,
                   robot_minutes=args.robot_minutes, groups=args.groups if args.groups is not None else b.groups)
    changes = {"budget": b}
    if args.learner_workers is not None:
        changes["learner_workers"] = args.learner_workers
    if args.rollout_actors is not None:
        changes["rollout_actors"] = args.rollout_actors
    if args.seed is not None:
        changes["seed"] = args.seed
    return cfg.replace(**changes)


def add_train_arguments(t) -> None:
    t.add_argument("--task", required=True, help="the task to train on")
    t.add_argument("--preset", default="default", help="debug or default")
    t.add_argument("--budget-minutes", type=float, default=None, help="online wall-clock minutes")
    t.add_argument("--robot-minutes", type=float, default=None, help="robot minutes (all robots)")
    t.add_argument("--groups", type=int, default=None, help="update groups")
    t.add_argument("--learner-workers", type=int, default=None, help="TorchTrainer workers")
    t.add_argument("--rollout-actors", type=int, default=None, help="rollout actors (robots)")
    t.add_argument("--seed", type=int, default=None, help="rollout seed")
    t.add_argument("--run-dir", default=None, help="run directory (default runs/train-<preset>/<task>)")
    t.add_argument("--sft-checkpoint", default=None, help="start from this policy instead of running SFT")
    t.add_argument("--encoder", default=None, help="pretrained encoder directory (made if absent)")
    t.add_argument("--mlflow-uri", default=None, help="tracking URI (default sqlite:///<run root>/mlflow.db)")
    t.add_argument("--experiment", default="rapolicy", help="MLflow experiment")
    t.add_argument("--quiet", action="store_true", help="no progress bars")


def _train(args) -> None:
    from .job import train

    cfg = train_config_from_args(args)
    run_dir = args.run_dir or f"runs/train-{args.preset}/{cfg.task}"
    s = train(cfg, run_dir, sft_checkpoint=args.sft_checkpoint, encoder_dir=args.encoder, mlflow_uri=args.mlflow_uri,
              experiment=args.experiment, progress=not args.quiet)
    print(f"success: SFT {s['sft_success'][0]}/{s['sft_success'][1]} -> RAPolicy "
          f"{s['final_success'][0]}/{s['final_success'][1]}; MLflow run {s['mlflow_run_id']}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rapolicy", description="RAPolicy on Ray: tasks, demos, training.")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demos", help="record scripted-expert demonstrations as Arrow files")
    d.add_argument("--task", required=True, help="plug-charger, pick-banana, stack-blocks, wipe-whiteboard, five-task")
    d.add_argument("--n", type=int, default=10, help="successful episodes per prompt (five-task: per prompt)")
    d.add_argument("--seed", type=int, default=0, help="reset seed of the first episode; episode k uses seed+k")
    d.add_argument("--out", required=True, help="empty directory to write meta.json and episode_*.arrow into")
    d.add_argument("--noise", type=float, default=0.0, help="expert action noise std (normalised units)")
    d.add_argument("--image-size", type=int, default=96, help="camera image side (px)")
    d.add_argument("--no-images", action="store_true", help="record proprio/state/actions only")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_demos)

    r = sub.add_parser("render", help="write a PNG of both cameras per task and a GIF of an expert episode")
    r.add_argument("--task", default="all", help="a task name or 'all'")
    r.add_argument("--out", required=True, help="directory for the images")
    r.add_argument("--size", type=int, default=256, help="image side (px)")
    r.add_argument("--seed", type=int, default=0, help="reset seed")
    r.add_argument("--no-gif", action="store_true", help="skip the expert-episode GIFs")
    r.set_defaults(func=_render)

    e = sub.add_parser("pretrain-encoder", help="pretrain the frozen vision encoder on frames of all five scenes")
    e.add_argument("--preset", default="default", help="debug, debug-state or default")
    e.add_argument("--out", required=True, help="directory for encoder.json + encoder.safetensors")
    e.add_argument("--quiet", action="store_true", help="no progress bars")
    e.set_defaults(func=_pretrain)

    s = sub.add_parser("sft", help="fine-tune the actor on demonstrations, save, evaluate")
    s.add_argument("--task", required=True, help="the task to fine-tune on")
    s.add_argument("--demos", type=int, default=None, help="demos per prompt (default 10; five-task 30)")
    s.add_argument("--preset", default="default", help="debug, debug-state or default")
    s.add_argument("--run-dir", default=None, help="where demos, checkpoint and sft.json go")
    s.add_argument("--encoder", default=None, help="pretrained encoder directory (made if absent)")
    s.add_argument("--demo-dir", default=None, help="recorded demos to use instead of recording new ones")
    s.add_argument("--noise", type=float, default=0.0, help="expert noise when recording the demos")
    s.add_argument("--trials", type=int, default=None, help="evaluation trials per prompt (20; five-task 10)")
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=_sft)

    v = sub.add_parser("eval", help="evaluate a checkpoint: seeded trials, no exploration noise")
    v.add_argument("--checkpoint", required=True, help="policy checkpoint directory")
    v.add_argument("--task", required=True, help="the task to evaluate on")
    v.add_argument("--trials", type=int, default=20, help="trials per prompt")
    v.add_argument("--flow-steps", type=int, default=None, help="Euler steps (default: the actor's)")
    v.add_argument("--quiet", action="store_true", help="no progress bars")
    v.set_defaults(func=_eval)

    t = sub.add_parser("train", help="SFT start (if none given), then online RAPolicy on Ray")
    add_train_arguments(t)
    t.set_defaults(func=_train)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except USER_ERRORS as e:
        # A user's mistake gets one clear line, not a traceback.
        print(f"rapolicy {args.command}: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
