"""``train``, ``sweep``, ``compare``, ``values``, ``diagnose``: the online runs and what is read from them."""

from __future__ import annotations

import sys

from ..core.numbers import count, finite, index, seed
from ..experiment.train_args import add_train_arguments, run_dir_name, train_config_from_args


def _train(args) -> None:
    from ..core.stats import rate_text
    from ..experiment.job import train

    if args.resume:
        from ..experiment.resume import config_for_resume

        cfg, run_dir = config_for_resume(args, train_config_from_args), args.resume
    else:
        cfg = train_config_from_args(args)
        run_dir = args.run_dir or f"runs/train-{args.preset}/{run_dir_name(cfg)}"
    s = train(cfg, run_dir, sft_checkpoint=args.sft_checkpoint, encoder_dir=args.encoder, mlflow_uri=args.mlflow_uri,
              experiment=args.experiment, resume=bool(args.resume), progress=not args.quiet)
    print(f"success: SFT {rate_text(*s['sft_success'])} -> {cfg.variant} {rate_text(*s['final_success'])}; "
          f"MLflow run {s['mlflow_run_id']}")


def _add_sweep_arguments(w) -> None:
    from ..experiment.sweep_args import add_sweep_arguments

    add_sweep_arguments(w)


def _sweep(args) -> None:
    from ..experiment.sweep import run_sweep
    from ..experiment.sweep_args import jobs_run_from_args, sweep_config_from_args

    if args.jobs:
        from ..experiment.jobs import run_jobs

        got = run_jobs(jobs_run_from_args(args))
        print(f"jobs {args.jobs}: {len(got['finished'])} finished, {len(got['skipped'])} skipped, "
              f"{len(got['failed'])} failed")
        if got["failed"]:
            raise SystemExit(1)
        return
    out = run_sweep(sweep_config_from_args(args))
    for name, error in out["failed"].items():
        print(f"failed: {name}: {error}", file=sys.stderr)
    print(f"sweep {out['sweep_id']}: {len(out['finished'])} finished, {len(out['failed'])} failed, "
          f"{len(out['skipped'])} skipped; `rapolicy compare --experiment {out['experiment']} --mlflow-uri "
          f"{out['uri']}`")
    if out["failed"]:
        raise SystemExit(1)


def _compare(args) -> None:
    from ..experiment.compare import compare
    from ..experiment.sweep_args import split
    from ..experiment.tracking import sqlite_uri

    uri = args.mlflow_uri or sqlite_uri(f"runs/sweep-{args.experiment}")
    out = compare(args.experiment, uri, args.out or f"runs/compare-{args.experiment}", sweep_id=args.sweep_id,
                  window=args.window, tasks=split(args.tasks or ""), variants=split(args.variants or ""))
    print(out["table"])
    print("\n".join(str(p) for p in out["paths"]))


def _values(args) -> None:
    from ..analysis.values import Disturbance, run_values

    disturbance = Disturbance(at=args.disturb_at, shift=tuple(args.disturb_shift)) if args.disturb else None
    out = run_values(args.checkpoint, args.task, policy_dir=args.policy, rollouts=args.rollouts,
                     disturbance=disturbance, out=args.out, seed=args.seed, policy_actor=args.policy_actor,
                     flow_steps=args.flow_steps, env=args.env, policy_class=args.policy_class,
                     log=None if args.quiet else print)
    print("\n".join(str(p) for p in (out.figure, out.series_json, out.series_csv)))


def add_online_commands(sub) -> None:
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
    c.add_argument("--window", type=count, default=5, help="log intervals the rollout curves average over")
    c.add_argument("--tasks", default=None, help="only these tasks, comma-separated (default: all)")
    c.add_argument("--variants", default=None, help="only these variants, in this order (e.g. an ablation figure)")
    c.set_defaults(func=_compare)

    a = sub.add_parser("values", help="plot the learned V(s_t) along rollouts, optionally with a disturbance")
    a.add_argument("--checkpoint", required=True, help="run directory (its newest learner.pt) or a learner.pt file")
    a.add_argument("--task", required=True, help="the task to roll out")
    a.add_argument("--policy", default=None, help="policy directory (default: the run's final_policy, else its SFT "
                   "checkpoint); the actor acting is the checkpoint's unless --policy-actor")
    a.add_argument("--policy-actor", action="store_true", help="act with the policy directory's own actor")
    a.add_argument("--rollouts", type=count, default=4, help="rollouts per panel (reset seeds seed, seed+1, ...)")
    a.add_argument("--disturb", action="store_true", help="add a right panel: the same seeds, the object knocked away")
    a.add_argument("--disturb-at", type=index, default=1, help="decision before which the object is knocked away")
    a.add_argument("--disturb-shift", type=finite, nargs=2, default=(0.06, 0.08), metavar=("DX", "DY"),
                   help="how far the object is moved on the table (m)")
    a.add_argument("--out", default=None, help="output directory (default <run dir>/values)")
    a.add_argument("--seed", type=seed, default=None, help="first reset seed (default: the evaluation seeds')")
    a.add_argument("--flow-steps", type=count, default=None, help="Euler steps (default: the actor's)")
    a.add_argument("--env", default="rapolicy_ray.envs:make_env", help="MODULE:FACTORY of the robot (default: the "
                   "sim; --disturb needs the sim)")
    a.add_argument("--policy-class", default="rapolicy_ray.policy.policy:Policy",
                   help="MODULE:CLASS whose load(directory, task) reads the policy (docs/POLICY.md)")
    a.add_argument("--quiet", action="store_true", help="no per-rollout lines")
    a.set_defaults(func=_values)

    g = sub.add_parser("diagnose", help="a run's instruments (critic vs Monte-Carlo return, weights, operator) as a PNG")
    g.add_argument("run_dir", help="a finished run's directory (holds summary.json)")
    g.add_argument("--out", default=None, help="PNG path (default <run dir>/instruments.png)")
    g.set_defaults(func=_diagnose)


def _diagnose(args) -> None:
    from ..analysis.diagnose import instrument_figure

    print(instrument_figure(args.run_dir, args.out))
