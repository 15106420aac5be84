"""Entrypoint for ``ray job submit --working-dir . -- python jobs/train.py --task ... [--preset ...]``.

Inside a job RAY_ADDRESS is set, so ``init_ray`` joins the cluster; the working
dir is a temporary copy, so the run directory and the MLflow URI default to
absolute paths under ``$RAPOLICY_RUN_ROOT`` (or ~/rapolicy-runs); the MLflow
URI is ``$MLFLOW_TRACKING_URI`` when set. The root may be an object store
(``RAPOLICY_RUN_ROOT=s3://bucket/prefix``, docs/CLUSTER.md). ``--resume RUN_DIR`` goes on with a
stopped run (its config, replay, learner checkpoint and MLflow run).
"""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rapolicy_ray.cli import USER_ERRORS, add_train_arguments, run_dir_name, train_config_from_args  # noqa: E402
from rapolicy_ray.core.numbers import OneLineParser  # noqa: E402
from rapolicy_ray.core.storage import is_uri  # noqa: E402
from rapolicy_ray.experiment.job import train  # noqa: E402
from rapolicy_ray.experiment.resume import config_for_resume  # noqa: E402
from rapolicy_ray.experiment.tracking import default_uri  # noqa: E402


def main(argv=None) -> int:
    p = OneLineParser(prog="jobs/train.py", description=__doc__)
    add_train_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except USER_ERRORS as e:
        # As `rapolicy train`: a user's mistake is one line (`ray job logs` shows it), exit status 2.
        print(f"jobs/train.py: error: {e}", file=sys.stderr)
        return 2


def absolute(where: str):
    """A local path made absolute (the job's working dir is a temporary copy); an object store's URI as it is."""
    return where.rstrip("/") if is_uri(where) else Path(where).resolve()


def run(args) -> int:
    if args.resume:  # the run's own config, MLflow run and URI (a given --mlflow-uri must match)
        cfg, run_dir, uri = config_for_resume(args, train_config_from_args), absolute(args.resume), args.mlflow_uri
    else:
        cfg = train_config_from_args(args)
        root = absolute(os.environ.get("RAPOLICY_RUN_ROOT", str(Path.home() / "rapolicy-runs")))
        name = f"train-{args.preset}/{run_dir_name(cfg)}"
        run_dir = absolute(args.run_dir) if args.run_dir else (f"{root}/{name}" if is_uri(root) else root / name)
        # MLFLOW_TRACKING_URI, else sqlite under the root (on a store: the run's own file, train() decides)
        uri = args.mlflow_uri or (None if is_uri(run_dir) else default_uri(run_dir.parent))
    s = train(cfg, run_dir, sft_checkpoint=args.sft_checkpoint, encoder_dir=args.encoder, mlflow_uri=uri,
              experiment=args.experiment, resume=bool(args.resume), progress=not args.quiet)
    uri = s["mlflow_uri"]
    print(f"success: SFT {s['sft_success'][0]}/{s['sft_success'][1]} -> {cfg.variant} "
          f"{s['final_success'][0]}/{s['final_success'][1]}; MLflow run {s['mlflow_run_id']} at {uri}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
