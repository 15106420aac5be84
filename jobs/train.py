"""Entrypoint for ``ray job submit --working-dir . -- python jobs/train.py --task ... [--preset ...]``.

Inside a job RAY_ADDRESS is set, so ``init_ray`` joins the cluster; the working
dir is a temporary copy, so the run directory and the MLflow URI default to
absolute paths under ``$RAPOLICY_RUN_ROOT`` (or ~/rapolicy-runs).
"""

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rapolicy_ray.cli import add_train_arguments, train_config_from_args  # noqa: E402
from rapolicy_ray.job import train  # noqa: E402
from rapolicy_ray.tracking import sqlite_uri  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    add_train_arguments(p)
    args = p.parse_args(argv)
    cfg = train_config_from_args(args)
    root = Path(os.environ.get("RAPOLICY_RUN_ROOT", Path.home() / "rapolicy-runs")).resolve()
    run_dir = Path(args.run_dir).resolve() if args.run_dir else root / f"train-{args.preset}" / cfg.task
    uri = args.mlflow_uri or sqlite_uri(run_dir.parent)
    s = train(cfg, run_dir, sft_checkpoint=args.sft_checkpoint, encoder_dir=args.encoder, mlflow_uri=uri,
              experiment=args.experiment, progress=not args.quiet)
    print(f"success: SFT {s['sft_success'][0]}/{s['sft_success'][1]} -> RAPolicy "
          f"{s['final_success'][0]}/{s['final_success'][1]}; MLflow run {s['mlflow_run_id']} at {uri}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
