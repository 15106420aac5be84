"""What a run is: the frozen TrainConfig and its presets, the SPEC §5 variants, `--set` overrides, placement.

May import workflows and everything below (each part's own config lives with its part); never Ray or MLflow."""
