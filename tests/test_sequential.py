"""Sequential (collect-then-train) mode: same components, rounds instead of concurrency."""

from rapolicy_ray.data.record import record_demos
from rapolicy_ray.envs import TASKS
from rapolicy_ray.learner.learner import LearnerConfig
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.distributed.sequential import SequentialConfig, run_sequential
from rapolicy_ray.config.train_config import Budget, train_preset


def test_rounds_alternate_collection_and_training(tmp_path):
    record_demos("stack-blocks", 1, seed=0, out=tmp_path / "demos", image_size=None, progress=False)
    policy = Policy.build("stack-blocks", 10, preset("debug-state").policy, state_dim=TASKS["stack-blocks"].state_dim)
    ckpt = policy.save(tmp_path / "sft")
    cfg = train_preset("debug").replace(task="stack-blocks", budget=Budget(online_minutes=5, groups=6),
                                        learner=LearnerConfig(batch_size=16, critic_warmup=20))
    out = run_sequential(cfg, SequentialConfig(episodes_per_round=2, groups_per_round=3), ckpt, tmp_path / "run",
                         log=lambda *a: None)
    assert out["groups"] == 6 and out["episodes"] == 4
    versions = [h["policy_versions"] for h in out["history"]]
    # Round 1 collected with version 0, round 2 with the weights deployed after 3 groups.
    assert versions[:2] == [[0], [0]] and versions[2:] == [[3], [3]]
    assert (tmp_path / "run" / "replay" / "open").exists()
