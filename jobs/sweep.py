"""Entrypoint for ``ray job submit --working-dir . -- python jobs/sweep.py --tasks ... --variants ... --seeds ...``.

The same arguments as ``rapolicy sweep``. Inside a job RAY_ADDRESS is set, so
the cells' Ray work joins the cluster; ``--concurrent N`` runs up to N cells at
once as Ray tasks (give such a sweep an MLflow server URI: sqlite dislikes
concurrent writers). The working dir is a temporary copy, so the run root and
the MLflow URI default to absolute paths under ``$RAPOLICY_RUN_ROOT`` (or
~/rapolicy-runs). A re-submitted sweep skips the cells already FINISHED.
"""

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rapolicy_ray.experiment.sweep import run_sweep  # noqa: E402
from rapolicy_ray.experiment.sweep_args import sweep_config_from_args  # noqa: E402
from rapolicy_ray.experiment.sweep_args import add_sweep_arguments  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    add_sweep_arguments(p)
    args = p.parse_args(argv)
    root = Path(os.environ.get("RAPOLICY_RUN_ROOT", Path.home() / "rapolicy-runs")).resolve()
    out = run_sweep(sweep_config_from_args(args, root=root))
    for name, error in out["failed"].items():
        print(f"failed: {name}: {error}", file=sys.stderr)
    print(f"sweep {out['sweep_id']}: {len(out['finished'])} finished, {len(out['failed'])} failed, "
          f"{len(out['skipped'])} skipped; MLflow {out['uri']}, experiment {out['experiment']}")
    return 1 if out["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
