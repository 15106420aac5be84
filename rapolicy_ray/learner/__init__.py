"""The Learner: one update group (critic steps, actor steps through an objective, EMA targets) on plain
tensors; runs and tests without Ray.

Imports objectives, the method and the model; never Ray, MLflow or the simulator."""
