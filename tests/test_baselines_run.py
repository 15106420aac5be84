"""The published baselines run end to end like every variant: `rapolicy train --variant NAME` on the debug
preset, on a real local Ray, MLflow (sqlite) and Arrow replay; each leaves what its algorithm makes."""

import mlflow
import numpy as np
import torch

from rapolicy_ray.config.train_config import Budget, train_preset
from rapolicy_ray.config.variants import apply_variant
from rapolicy_ray.experiment.job import train
from rapolicy_ray.experiment.tracking import sqlite_uri
from rapolicy_ray.policy.gaussian import GaussianActor
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.replay.buffer import ReplayBuffer


def short(variant: str):
    return apply_variant(train_preset("debug"), variant).replace(budget=Budget(online_minutes=3.0, groups=6)).check()


def history(tmp_path, s, key):
    mlflow.set_tracking_uri(sqlite_uri(tmp_path))
    return [m.value for m in mlflow.tracking.MlflowClient().get_metric_history(s["mlflow_run_id"], key)]


def test_hil_serl_trains_a_one_step_gaussian_from_scratch_with_demos_and_interventions_as_its_demo_rows(
        ray_local, tmp_path):
    cfg = short("hil-serl")
    s = train(cfg, tmp_path / "run", experiment="baselines", progress=False, log=lambda *a: None)
    assert s["groups"] == 6 and s["episodes"] > 0
    final = Policy.load(s["final_policy"])
    assert isinstance(final.actor, GaussianActor) and final.chunk_len == 1
    # Its start is its own: no SFT steps, the demos only standardise the inputs.
    start = Policy.load(tmp_path / "run" / "sft" / "policy")
    assert isinstance(start.actor, GaussianActor)
    assert not torch.equal(start.actor.log_alpha, final.actor.log_alpha)  # the temperature learned
    alpha = history(tmp_path, s, "actor/alpha")
    assert alpha and len(history(tmp_path, s, "loss/actor")) == 6  # no warm-up: the actor moves every group
    # One transition per control step; the demo buffer is the demos and the interventions, nothing else.
    back = ReplayBuffer.recover(tmp_path / "run" / "replay", top_k=cfg.fastest_successes)
    assert back.dims.chunk_len == 1
    n = back.store.n
    offline = back.store.cols["policy_version"][:n] == -1
    intervened = back.store.cols["intervened"][:n].any(axis=1)
    assert offline.sum() > 0 and set(back.demo_rows()) == set(np.flatnonzero(offline | intervened))


def test_aloe_runs_its_five_head_critic_and_weighs_against_the_policys_value(ray_local, tmp_path):
    cfg = short("aloe")
    s = train(cfg, tmp_path / "run", experiment="baselines", progress=False, log=lambda *a: None)
    assert s["groups"] == 6 and s["episodes"] > 0
    state = torch.load(sorted((tmp_path / "run" / "ray_results").rglob("learner.pt"))[-1], weights_only=True)
    assert {k.split(".")[0] for k in state["critic"] if k[0] == "q" and k[1].isdigit()} == {f"q{i}" for i in range(1, 6)}
    assert history(tmp_path, s, "critic/policy_value_mean")  # the advantage's baseline is V^pi, logged


def test_expo_ft_wraps_the_sft_policy_and_publishes_its_selector(ray_local, tmp_path):
    cfg = short("expo-ft")
    s = train(cfg, tmp_path / "run", experiment="baselines", progress=False, log=lambda *a: None)
    assert s["groups"] == 6 and s["episodes"] > 0
    start, final = Policy.load(tmp_path / "run" / "start" / "policy"), Policy.load(s["final_policy"])
    sft = Policy.load(tmp_path / "run" / "sft" / "policy")
    f, p, z = torch.randn(2, sft.feature_dim), torch.randn(2, 11), torch.randn(2, sft.chunk_len, sft.action_dim)
    assert torch.equal(start.actor.base.sample(f, p, z), sft.actor.sample(f, p, z))  # the SFT policy is its base
    moved = [not torch.equal(a, b) for a, b in zip(start.actor.selector.parameters(), final.actor.selector.parameters())]
    assert all(moved)  # the published selector is the learner's critic, not the start's random one
    assert history(tmp_path, s, "actor/edit_q")
