"""The frozen state read-out (policy/readout.py, notebook §21): fitted on real expert frames, carried by the
checkpoint, and what the actor reads."""

import dataclasses
import shutil

import numpy as np
import pytest
import torch

from rapolicy_ray.envs import TASKS, EnvConfig, make_env
from rapolicy_ray.policy.config import PolicyConfig, preset
from rapolicy_ray.policy.policy import Policy, with_readout
from rapolicy_ray.policy.readout import ReadoutEncoder
from rapolicy_ray.policy.state_features import state_features
from rapolicy_ray.workflows.pretrain import SHIPPED_ENCODER, load_pretrained_encoder
from rapolicy_ray.workflows.readout import ensure_state_readout, fit_state_readout, readout_path

TASK = "plug-charger"
CONFIG = dataclasses.replace(preset("debug").policy, state_readout=0.005)


def observations(n=3, size=32, with_state=False):
    env = make_env(TASK, EnvConfig(image_size=size))
    out = [env.reset(seed=s) for s in range(n)]
    env.close()
    obs = [o for o, _ in out]
    return (obs, np.stack([i["privileged"] for _, i in out])) if with_state else obs


@pytest.fixture(scope="module", params=[False, True], ids=["linear", "keypoint-terms"])
def fitted(request):
    policy = Policy.build(TASK, 5, CONFIG, state_dim=TASKS[TASK].state_dim)
    config = dataclasses.replace(CONFIG, readout_episodes=3, readout_keypoint_terms=request.param)
    info = fit_state_readout(policy.encoder, TASK, config, log=lambda *_: None)
    return policy, info


def test_features_end_with_the_readout_of_the_base_features(fitted):
    policy, info = fitted
    assert isinstance(policy.encoder, ReadoutEncoder) and info["frames"] > 50
    # The keypoint terms: both cameras' x, y of the charger's and the socket's channels, with the proprio.
    assert len(policy.encoder.readout.columns) == (8 if info["keypoint_terms"] else 0)
    obs, truth = observations(with_state=True)
    f = policy.encode(obs)
    base = policy.encoder.base.encode(obs)
    proprio = np.stack([o["proprio"] for o in obs])
    assert f.shape == (3, policy.feature_dim) and np.array_equal(f[:, :base.shape[1]], base)
    state_hat = policy.encoder.readout.state(base, proprio)
    assert np.allclose(f[:, base.shape[1]:], state_features(TASK, 0.005, state_hat, proprio), atol=1e-6)
    # Fitted, not zeros: the read-out moves with the scene and tracks the true state better than its mean does.
    assert np.abs(state_hat - truth).mean() < np.abs(truth - truth.mean(0)).mean() + 0.05
    assert not np.allclose(state_hat[0], state_hat[1])


def test_the_checkpoint_carries_the_readout(fitted, tmp_path):
    policy, _ = fitted
    obs = observations(2)
    loaded = Policy.load(policy.save(tmp_path / "p"), task=TASK)
    assert loaded.config.state_readout == 0.005
    assert torch.equal(loaded.encoder.readout.columns, policy.encoder.readout.columns)
    assert np.array_equal(loaded.encode(obs), policy.encode(obs))


def test_readout_only_features_are_the_readouts_alone(fitted, tmp_path):
    policy, _ = fitted
    config = dataclasses.replace(CONFIG, readout_only=True)
    only = Policy.build(TASK, 5, config, state_dim=TASKS[TASK].state_dim)
    only.encoder.base.load_state_dict(policy.encoder.base.state_dict())
    only.encoder.readout = policy.encoder.readout  # the same fitted read-out, without the features beside it
    obs = observations(2)
    full = policy.encode(obs)
    assert only.feature_dim == policy.encoder.readout.feature_dim < policy.feature_dim
    assert only.actor.cond[0].in_features < policy.actor.cond[0].in_features  # the actor is sized for it
    assert np.array_equal(only.encode(obs), full[:, policy.feature_dim - only.feature_dim:])
    loaded = Policy.load(only.save(tmp_path / "p"), task=TASK)
    assert loaded.config.readout_only and np.array_equal(loaded.encode(obs), only.encode(obs))


def test_bad_readout_settings_are_named():
    with pytest.raises(ValueError, match="state_readout .* needs the vision encoder"):
        dataclasses.replace(preset("debug-state").policy, state_readout=0.005)
    with pytest.raises(ValueError, match="needs the vision encoder and a scale above 0"):
        PolicyConfig(state_readout=0.0)
    with pytest.raises(ValueError, match="readout_only needs a state read-out"):
        PolicyConfig(readout_only=True)
    policy = Policy.build(TASK, 5, CONFIG, state_dim=TASKS[TASK].state_dim)
    o = observations(1)[0]
    with pytest.raises(ValueError, match="pass the frames' proprio"):
        policy.encoder.encode_arrays(o["wrist_rgb"][None], o["scene_rgb"][None], [o["instruction"]])


def test_an_encoder_directory_keeps_its_readouts_and_refits_for_another_recipe(tmp_path):
    d = tmp_path / "encoder"
    d.mkdir()
    for name in ("encoder.json", "encoder.safetensors"):
        shutil.copy(SHIPPED_ENCODER / name, d / name)
    config = dataclasses.replace(preset("default").policy, readout_episodes=2)
    logs = []

    def readout_of(cfg):
        encoder = with_readout(load_pretrained_encoder(d), TASK, TASKS[TASK].state_dim, cfg)
        ensure_state_readout(encoder, TASK, cfg, log=logs.append)
        return encoder.readout

    first = readout_of(config)
    path = readout_path(d, TASK)
    assert path.exists() and "fitted on" in logs[-1]
    again = readout_of(config)  # kept: loaded, not gathered again
    assert "keeps" in logs[-1] and torch.equal(again.weight, first.weight) and torch.equal(again.columns, first.columns)
    other = readout_of(dataclasses.replace(config, readout_ridge=1.0))  # another recipe: fitted again, kept instead
    assert "fitted on" in logs[-1] and not torch.allclose(other.weight, first.weight)
    misaimed = readout_of(dataclasses.replace(config, readout_misaim_episodes=2))  # its own recipe: fitted again
    assert "and 2 misaimed ones" in logs[-1] and not torch.allclose(misaimed.weight, first.weight)
    assert "and 2 misaimed ones" not in " ".join(logs[:-1])
    path.write_bytes(path.read_bytes()[:200])
    with pytest.raises(ValueError, match="rapolicy pretrain-encoder --readouts-only"):
        readout_of(dataclasses.replace(config, readout_ridge=1.0))
