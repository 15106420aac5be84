"""Repeat the learning check from a fixed SFT checkpoint (the notebook §4).

    python benchmarks/learning/repeat_check.py NAME GROUPS [KEY=VALUE ...]

The `state` preset on plug-charger for GROUPS update groups from
runs/sft-state/plug-charger-10/policy, KEY=VALUE overrides as `--set`; writes runs/lc/NAME.
"""
import sys
import ray
from rapolicy_ray.experiment.job import train
from rapolicy_ray.config.overrides import apply_overrides
from rapolicy_ray.config.train_config import Budget, train_preset
name, groups = sys.argv[1], int(sys.argv[2])
cfg = apply_overrides(train_preset("state").replace(task="plug-charger", seed=0, budget=Budget(online_minutes=15.0, groups=groups)), sys.argv[3:])
ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
s = train(cfg, f"runs/lc/{name}", sft_checkpoint="runs/sft-state/plug-charger-10/policy", experiment="lc", progress=False, log=lambda *a: None)
print(name, sys.argv[3:], "SFT", s["sft_success"], "->", s["final_success"], "episodes", s["episodes"], "groups", s["groups"], flush=True)
