"""Entrypoint for ``ray job submit --working-dir . -- python jobs/train.py --task ... [--preset ...]``.

Inside a job RAY_ADDRESS is set, so ``init_ray`` joins the cluster; the working
dir is a temporary copy, so the run directory and the MLflow URI default to
absolute paths under ``$RAPOLICY_RUN_ROOT`` (or ~/rapolicy-runs); the MLflow
URI is ``$MLFLOW_TRACKING_URI`` when set. ``--resume RUN_DIR`` goes on with a
stopped run (its config, replay, learner checkpoint and MLflow run).
"""

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rapolicy_ray.cli import USER_ERRORS, add_train_arguments, run_dir_name, train_config_from_args  # noqa: E402
from rapolicy_ray.experiment.job import train  # noqa: E402
from rapolicy_ray.experiment.resume import config_for_resume  # noqa: E402
from rapolicy_ray.experiment.tracking import default_uri  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    add_train_arguments(p)
    args = p.parse_args(argv)
    try:
        return run(args)
    except USER_ERRORS as e:
        # As `rapolicy train`: a user's mistake is one line (`ray job logs` shows it), exit status 2.
        print(f"jobs/train.py: error: {e}", file=sys.stderr)
        return 2


def run(args) -> int:
    if args.resume:  # the run's own config, MLflow run and URI (a given --mlflow-uri must match)
        cfg, run_dir, uri = config_for_resume(args, train_config_from_args), Path(args.resume).resolve(), args.mlflow_uri
    else:
        cfg = train_config_from_args(args)
        root = Path(os.environ.get("RAPOLICY_RUN_ROOT", Path.home() / "rapolicy-runs")).resolve()
        run_dir = Path(args.run_dir).resolve() if args.run_dir else root / f"train-{args.preset}" / run_dir_name(cfg)
        uri = args.mlflow_uri or default_uri(run_dir.parent)  # MLFLOW_TRACKING_URI, else sqlite under the root
    s = train(cfg, run_dir, sft_checkpoint=args.sft_checkpoint, encoder_dir=args.encoder, mlflow_uri=uri,
              experiment=args.experiment, resume=bool(args.resume), progress=not args.quiet)
    uri = s["mlflow_uri"]
    print(f"success: SFT {s['sft_success'][0]}/{s['sft_success'][1]} -> {cfg.variant} "
          f"{s['final_success'][0]}/{s['final_success'][1]}; MLflow run {s['mlflow_run_id']} at {uri}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
