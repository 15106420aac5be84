"""What a researcher runs: one training job, sweeps over variants and seeds, resuming, MLflow tracking,
the comparison tables.

Top of the package below the command line; with analysis, the only layer that imports MLflow."""
