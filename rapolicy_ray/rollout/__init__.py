"""The RolloutWorker: one robot cell, its rollout policy and operator, per-chunk execution, finished episodes.

Plain class (made remote by distributed); imports the envs' chunk execution and the replay schema."""
