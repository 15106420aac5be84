"""The loop on Ray: the rollout, replay and weight-store actors, the TorchTrainer group, the paced clock
between them, periodic evaluation, the sequential comparison, cluster addresses.

The only layer that imports `ray`; the plain classes it wraps (RolloutWorker, ReplayBuffer, Learner) live below
and run without it."""
