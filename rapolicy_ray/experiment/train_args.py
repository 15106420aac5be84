"""The ``train`` command line and the TrainConfig it asks for (shared with ``jobs/train.py``)."""

from __future__ import annotations


def train_config_from_args(args, base=None):
    """The TrainConfig a ``train`` command line asks for (shared with jobs/train.py); ``base``: instead of the preset
    (a resumed run's own config)."""
    from ..config.train_config import Budget, train_preset
    from ..config.variants import apply_variant

    if args.task is None:
        raise ValueError("--task is required (unless --resume RUN_DIR)")
    # The variant edits the preset first, so --set and the flags below refine the variant, not the reverse.
    cfg = apply_variant((base or train_preset(args.preset)).replace(task=args.task),
                        getattr(args, "variant", "rapolicy"))
    cfg = _with_factories(cfg, args)
    if getattr(args, "operator", None) and ":" not in args.operator:
        from ..core.choices import pick
        from ..experts.operator import OPERATOR_PRESETS

        # Before --set, so `--operator person --set operator.attention=0.5` refines the person.
        cfg = cfg.replace(operator=pick(OPERATOR_PRESETS, args.operator, "operator"))
    if getattr(args, "set", None):
        # Before the flags: `--learner-workers 3 --set learner.batch_size=111` is valid once both apply.
        cfg = cfg.with_overrides(args.set)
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
    for role in ("rollout", "learner", "replay"):  # --ROLE-resources: the named resources of that placement
        if text := getattr(args, f"{role}_resources", None):
            from ..config.placement import Placement, parse_resources

            p = getattr(cfg, f"{role}_placement") or Placement()
            changes[f"{role}_placement"] = Placement(p.num_cpus, p.num_gpus, parse_resources(text, f"--{role}-resources"))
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


#: The train presets' and variants' names for ``--help``, without importing torch to list them (a test keeps them
#: equal to TRAIN_PRESETS and VARIANTS).
PRESET_NAMES = "debug, state, state-rel, state-rel-wide, vision, default"
VARIANT_NAMES = ("rapolicy, flow-steps-2, flow-steps-3, predicted-action-target, flow-matching-actor, hg-dagger, "
                 "takeover-cost, takeover-cost-own, demo-actor, actor-reset, actor-average, fastest-autonomous, "
                 "sequential, sft, hil-serl, expo-ft, aloe")


def add_budget_arguments(p, each: str = "") -> None:
    """The budget and the worker counts (``train``; ``sweep``: ``each`` " per cell")."""
    from ..core.numbers import count, positive

    for flag, kind, what in (("--budget-minutes", positive, "online wall-clock minutes"),
                             ("--robot-minutes", positive, "robot minutes (all robots)"),
                             ("--groups", count, "update groups"), ("--learner-workers", count, "TorchTrainer workers"),
                             ("--rollout-actors", count, "rollout actors (robots)")):
        p.add_argument(flag, type=kind, default=None, help=what + each)


def add_train_arguments(t) -> None:
    from ..core.numbers import seed

    t.add_argument("--task", default=None, help="the task to train on (required unless --resume)")
    t.add_argument("--preset", default="default", help=f"train preset: {PRESET_NAMES}")
    t.add_argument("--variant", default="rapolicy", help=f"SPEC §5 comparison or published baseline (docs/BASELINES.md): "
                   f"{VARIANT_NAMES}")
    t.add_argument("--operator", default=None, help="simulated operator: perfect (the preset's), person or poor "
                   "(docs/OPERATOR.md; --set operator.FIELD=... refines it), or MODULE:FACTORY, a callable "
                   "(env, seed) -> Operator: a person's teleop device")
    t.add_argument("--env", default=None, metavar="MODULE:FACTORY",
                   help="the robot: a callable (task, EnvConfig) -> RobotEnv (default: the MuJoCo simulation)")
    t.add_argument("--policy-class", default=None, metavar="MODULE:CLASS",
                   help="the VLA: a class whose load(directory, task=None) returns a VLAPolicy (docs/POLICY.md)")
    add_budget_arguments(t)
    t.add_argument("--seed", type=seed, default=None, help="rollout seed")
    t.add_argument("--run-dir", default=None, help="run directory (default runs/train-<preset>/<task>)")
    t.add_argument("--sft-checkpoint", default=None, help="start from this policy (its folder, or the folder's s3:// URI: copied into the run) "
                   "instead of running SFT")
    t.add_argument("--encoder", default=None, help="pretrained encoder directory, made if absent "
                   "(default: the one shipped with the package, docs/ENCODER.md)")
    t.add_argument("--mlflow-uri", default=None, help="tracking URI (default $MLFLOW_TRACKING_URI, else sqlite:///<run root>/mlflow.db)")
    t.add_argument("--experiment", default="rapolicy", help="MLflow experiment")
    t.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config field, e.g. --set learner.losses.beta=0.1, or the policy preset's: "
                   "--set policy.actor.hidden=128, sft.steps=2000 (repeatable)")
    t.add_argument("--use-gpu", action="store_true", help="one GPU per learner worker (NCCL); CPU and gloo otherwise")
    t.add_argument("--rollout-resources", default=None, metavar="RESOURCES",
                   help="custom Ray resources per rollout actor: sim=1 or '{\"sim\": 1}' (the CPU nodes advertise sim)")
    t.add_argument("--learner-resources", default=None, metavar="RESOURCES",
                   help="custom Ray resources per learner worker: learner=1 (the nodes that should train advertise it)")
    t.add_argument("--replay-resources", default=None, metavar="RESOURCES",
                   help="custom Ray resources of the replay actor: replay=1 (needs an s3:// run root; default: the "
                        "driver's node)")
    t.add_argument("--resume", default=None, metavar="RUN_DIR",
                   help="go on with this stopped run (its config; flags may only extend the budget)")
    t.add_argument("--quiet", action="store_true", help="no progress bars")
