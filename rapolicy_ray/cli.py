"""The ``rapolicy`` command line. Subcommands grow with the framework."""

from __future__ import annotations

import argparse
import sys

USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, KeyError, ConnectionError)


def _demos(args) -> None:
    from .data.record import record_demos

    s = record_demos(args.task, args.n, args.seed, args.out, noise=args.noise,
                     image_size=None if args.no_images else args.image_size, progress=not args.quiet)
    print(f"recorded {s.episodes} successful {s.task} episodes in {s.attempts} attempts -> {s.out}")


def _render(args) -> None:
    from .analysis.render import render_tasks

    for path in render_tasks(args.task, args.out, size=args.size, seed=args.seed, gif=not args.no_gif):
        print(path)


def _pretrain(args) -> None:
    from .policy.config import preset
    from .workflows.pretrain import pretrain_encoder

    p = preset(args.preset)
    if p.policy.encoder.kind == "state":
        raise ValueError(f"preset {args.preset!r} uses the state encoder: there is nothing to pretrain")
    pretrain_encoder(args.out, p.policy.encoder, p.pretrain, progress=not args.quiet)


def _sft(args) -> None:
    from .policy.config import preset
    from .workflows.workflow import run_sft

    run_dir = args.run_dir or f"runs/sft-{args.preset}/{args.task}"
    ckpt, result = run_sft(args.task, preset(args.preset), run_dir, demos=args.demos, encoder_dir=args.encoder,
                           demo_dir=args.demo_dir, noise=args.noise, trials=args.trials, progress=not args.quiet)
    print(result.table())
    print(f"checkpoint: {ckpt}")


def _eval(args) -> None:
    from .config.builder import Builder, Factories
    from .config.train_config import TrainConfig
    from .envs import resolve_task
    from .workflows.evaluate import EVAL_SEED, evaluate

    task = resolve_task(args.task)
    build = Builder(TrainConfig(factories=Factories(env=args.env, policy=args.policy_class).check()))
    policy = build.policy(args.checkpoint, task=task)
    seed = EVAL_SEED if args.seed is None else args.seed
    print(evaluate(policy, task, args.trials, seed=seed, steps=args.flow_steps, progress=not args.quiet,
                   make_env=build.env).table())


def train_config_from_args(args, base=None):
    """The TrainConfig a ``train`` command line asks for (shared with jobs/train.py); ``base``: instead of the preset
    (a resumed run's own config)."""
    from .config.train_config import Budget, train_preset
    from .config.variants import apply_variant

    if args.task is None:
        raise ValueError("--task is required (unless --resume RUN_DIR)")
    # The variant edits the preset first, so --set and the flags below refine the variant, not the reverse.
    cfg = apply_variant((base or train_preset(args.preset)).replace(task=args.task),
                        getattr(args, "variant", "rapolicy"))
    cfg = _with_factories(cfg, args)
    if getattr(args, "operator", None) and ":" not in args.operator:
        from .core.choices import pick
        from .experts.operator import OPERATOR_PRESETS

        # Before --set, so `--operator person --set operator.attention=0.5` refines the person.
        cfg = cfg.replace(operator=pick(OPERATOR_PRESETS, args.operator, "operator"))
    if getattr(args, "set", None):
        from .config.overrides import apply_overrides

        # Before the flags: `--learner-workers 3 --set learner.batch_size=111` is valid once both apply.
        cfg = apply_overrides(cfg, args.set)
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
    if getattr(args, "use_gpu", False):
        changes["use_gpu"] = True
    if getattr(args, "rollout_resources", None):
        from .config.placement import Placement, parse_resources

        p = cfg.rollout_placement
        changes["rollout_placement"] = Placement(p.num_cpus, p.num_gpus, parse_resources(args.rollout_resources))
    return cfg.replace(**changes)


def _with_factories(cfg, args):
    """``--env``, ``--policy-class`` and an ``--operator MODULE:FACTORY``: a user's robot, VLA and teleop device."""
    import dataclasses

    changes = {"env": getattr(args, "env", None), "policy": getattr(args, "policy_class", None),
               "operator": args.operator if ":" in (getattr(args, "operator", None) or "") else None}
    changes = {k: v for k, v in changes.items() if v is not None}
    return cfg.replace(factories=dataclasses.replace(cfg.factories, **changes)) if changes else cfg


def run_dir_name(cfg) -> str:
    """The default run directory's name: the task, and the variant unless it is the method (replay dirs differ)."""
    return cfg.task if cfg.variant == "rapolicy" else f"{cfg.task}-{cfg.variant}"


def add_train_arguments(t) -> None:
    t.add_argument("--task", default=None, help="the task to train on (required unless --resume)")
    t.add_argument("--preset", default="default", help="train preset: debug, state or default")
    t.add_argument("--variant", default="rapolicy", help="SPEC §5 comparison: rapolicy, flow-steps-2, flow-steps-3, "
                   "predicted-action-target, flow-matching-actor, hg-dagger, sequential, sft")
    t.add_argument("--operator", default=None, help="simulated operator: perfect (the preset's), person or poor "
                   "(docs/OPERATOR.md; --set operator.FIELD=... refines it), or MODULE:FACTORY, a callable "
                   "(env, seed) -> Operator: a person's teleop device")
    t.add_argument("--env", default=None, metavar="MODULE:FACTORY",
                   help="the robot: a callable (task, EnvConfig) -> RobotEnv (default: the MuJoCo simulation)")
    t.add_argument("--policy-class", default=None, metavar="MODULE:CLASS",
                   help="the VLA: a class whose load(directory, task=None) returns a VLAPolicy (docs/POLICY.md)")
    t.add_argument("--budget-minutes", type=float, default=None, help="online wall-clock minutes")
    t.add_argument("--robot-minutes", type=float, default=None, help="robot minutes (all robots)")
    t.add_argument("--groups", type=int, default=None, help="update groups")
    t.add_argument("--learner-workers", type=int, default=None, help="TorchTrainer workers")
    t.add_argument("--rollout-actors", type=int, default=None, help="rollout actors (robots)")
    t.add_argument("--seed", type=int, default=None, help="rollout seed")
    t.add_argument("--run-dir", default=None, help="run directory (default runs/train-<preset>/<task>)")
    t.add_argument("--sft-checkpoint", default=None, help="start from this policy instead of running SFT")
    t.add_argument("--encoder", default=None, help="pretrained encoder directory, made if absent "
                   "(default: the one shipped with the package, docs/ENCODER.md)")
    t.add_argument("--mlflow-uri", default=None, help="tracking URI (default $MLFLOW_TRACKING_URI, else sqlite:///<run root>/mlflow.db)")
    t.add_argument("--experiment", default="rapolicy", help="MLflow experiment")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config field, e.g. --set learner.losses.beta=0.1 (repeatable)")
    t.add_argument("--use-gpu", action="store_true", help="one GPU per learner worker (NCCL); CPU and gloo otherwise")
    t.add_argument("--rollout-resources", default=None, metavar="RESOURCES",
                   help="custom Ray resources per rollout actor: sim=1 or '{\"sim\": 1}' (the CPU nodes advertise sim)")
    t.add_argument("--resume", default=None, metavar="RUN_DIR",
                   help="go on with this stopped run (its config; flags may only extend the budget)")
    t.add_argument("--quiet", action="store_true", help="no progress bars")


def _train(args) -> None:
    from .core.stats import rate_text
    from .experiment.job import train

    if args.resume:
        from .experiment.resume import config_for_resume

        cfg, run_dir = config_for_resume(args, train_config_from_args), args.resume
    else:
        cfg = train_config_from_args(args)
        run_dir = args.run_dir or f"runs/train-{args.preset}/{run_dir_name(cfg)}"
    s = train(cfg, run_dir, sft_checkpoint=args.sft_checkpoint, encoder_dir=args.encoder, mlflow_uri=args.mlflow_uri,
              experiment=args.experiment, resume=bool(args.resume), progress=not args.quiet)
    print(f"success: SFT {rate_text(*s['sft_success'])} -> {cfg.variant} {rate_text(*s['final_success'])}; "
          f"MLflow run {s['mlflow_run_id']}")


def _add_sweep_arguments(w) -> None:
    from .experiment.sweep_args import add_sweep_arguments

    add_sweep_arguments(w)


def _sweep(args) -> None:
    from .experiment.sweep import run_sweep, sweep_config_from_args

    out = run_sweep(sweep_config_from_args(args))
    for name, error in out["failed"].items():
        print(f"failed: {name}: {error}", file=sys.stderr)
    print(f"sweep {out['sweep_id']}: {len(out['finished'])} finished, {len(out['failed'])} failed, "
          f"{len(out['skipped'])} skipped; `rapolicy compare --experiment {out['experiment']} --mlflow-uri "
          f"{out['uri']}`")
    if out["failed"]:
        raise SystemExit(1)


def _compare(args) -> None:
    from .experiment.compare import compare
    from .experiment.tracking import sqlite_uri

    uri = args.mlflow_uri or sqlite_uri(f"runs/sweep-{args.experiment}")
    from .experiment.sweep import split

    out = compare(args.experiment, uri, args.out or f"runs/compare-{args.experiment}", sweep_id=args.sweep_id,
                  window=args.window, tasks=split(args.tasks or ""), variants=split(args.variants or ""))
    print(out["table"])
    print("\n".join(str(p) for p in out["paths"]))


def _values(args) -> None:
    from .analysis.values import Disturbance, run_values

    disturbance = Disturbance(at=args.disturb_at, shift=tuple(args.disturb_shift)) if args.disturb else None
    out = run_values(args.checkpoint, args.task, policy_dir=args.policy, rollouts=args.rollouts,
                     disturbance=disturbance, out=args.out, seed=args.seed, policy_actor=args.policy_actor,
                     flow_steps=args.flow_steps, log=None if args.quiet else print)
    print("\n".join(str(p) for p in (out.figure, out.series_json, out.series_csv)))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rapolicy", description="RAPolicy on Ray: tasks, demos, training.")
    sub = p.add_subparsers(dest="command", required=True)
    _add_policy_commands(sub)
    _add_online_commands(sub)
    return p


def _add_policy_commands(sub) -> None:
    """demos, render, pretrain-encoder, sft, eval: everything before the online phase."""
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
    s.add_argument("--encoder", default=None, help="pretrained encoder directory, made if absent "
                   "(default: the one shipped with the package, docs/ENCODER.md)")
    s.add_argument("--demo-dir", default=None, help="recorded demos to use instead of recording new ones")
    s.add_argument("--noise", type=float, default=0.0, help="expert noise when recording the demos")
    s.add_argument("--trials", type=int, default=None, help="evaluation trials per prompt (20; five-task 10)")
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=_sft)

    v = sub.add_parser("eval", help="evaluate a checkpoint: seeded trials, no exploration noise")
    v.add_argument("--checkpoint", required=True, help="policy checkpoint directory")
    v.add_argument("--task", required=True, help="the task to evaluate on")
    v.add_argument("--trials", type=int, default=20, help="trials per prompt")
    v.add_argument("--seed", type=int, default=None, help="reset seed of the first trial; trial k uses seed+k "
                   "(default: the project's evaluation seeds, 1000000..., unseen by demos and training)")
    v.add_argument("--flow-steps", type=int, default=None, help="Euler steps (default: the actor's)")
    v.add_argument("--env", default="rapolicy_ray.envs:make_env", help="MODULE:FACTORY of the robot (default: the sim)")
    v.add_argument("--policy-class", default="rapolicy_ray.policy.policy:Policy",
                   help="MODULE:CLASS whose load(directory, task) reads the checkpoint (docs/POLICY.md)")
    v.add_argument("--quiet", action="store_true", help="no progress bars")
    v.set_defaults(func=_eval)


def _add_online_commands(sub) -> None:
    """train, sweep, compare, values: the online runs and what is read from them."""
    t = sub.add_parser("train", help="SFT start (if none given), then online RAPolicy on Ray")
    add_train_arguments(t)
    t.set_defaults(func=_train)

    w = sub.add_parser("sweep", help="every (task, variant, seed) as its own MLflow run; re-runs skip finished cells")
    _add_sweep_arguments(w)
    w.set_defaults(func=_sweep)

    c = sub.add_parser("compare", help="an experiment's runs as a results table, rollout figures, group times")
    c.add_argument("--experiment", required=True, help="MLflow experiment (a sweep's --experiment)")
    c.add_argument("--mlflow-uri", default=None, help="tracking URI (default: the sweep's, "
                   "sqlite:///runs/sweep-<experiment>/mlflow.db)")
    c.add_argument("--sweep-id", default=None, help="only the runs of this sweep (default: every run)")
    c.add_argument("--out", default=None, help="output directory (default runs/compare-<experiment>)")
    c.add_argument("--window", type=int, default=5, help="log intervals the rollout curves average over")
    c.add_argument("--tasks", default=None, help="only these tasks, comma-separated (default: all)")
    c.add_argument("--variants", default=None, help="only these variants, in this order (e.g. an ablation figure)")
    c.set_defaults(func=_compare)

    a = sub.add_parser("values", help="plot the learned V(s_t) along rollouts, optionally with a disturbance")
    a.add_argument("--checkpoint", required=True, help="run directory (its newest learner.pt) or a learner.pt file")
    a.add_argument("--task", required=True, help="the task to roll out")
    a.add_argument("--policy", default=None, help="policy directory (default: the run's final_policy, else its SFT "
                   "checkpoint); the actor acting is the checkpoint's unless --policy-actor")
    a.add_argument("--policy-actor", action="store_true", help="act with the policy directory's own actor")
    a.add_argument("--rollouts", type=int, default=4, help="rollouts per panel (reset seeds seed, seed+1, ...)")
    a.add_argument("--disturb", action="store_true", help="add a right panel: the same seeds, the object knocked away")
    a.add_argument("--disturb-at", type=int, default=1, help="decision before which the object is knocked away")
    a.add_argument("--disturb-shift", type=float, nargs=2, default=(0.06, 0.08), metavar=("DX", "DY"),
                   help="how far the object is moved on the table (m)")
    a.add_argument("--out", default=None, help="output directory (default <run dir>/values)")
    a.add_argument("--seed", type=int, default=None, help="first reset seed (default: the evaluation seeds')")
    a.add_argument("--flow-steps", type=int, default=None, help="Euler steps (default: the actor's)")
    a.add_argument("--quiet", action="store_true", help="no per-rollout lines")
    a.set_defaults(func=_values)

    g = sub.add_parser("diagnose", help="a run's instruments (critic vs Monte-Carlo return, weights, operator) as a PNG")
    g.add_argument("run_dir", help="a finished run's directory (holds summary.json)")
    g.add_argument("--out", default=None, help="PNG path (default <run dir>/instruments.png)")
    g.set_defaults(func=_diagnose)


def _diagnose(args) -> None:
    from .analysis.diagnose import instrument_figure

    print(instrument_figure(args.run_dir, args.out))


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
