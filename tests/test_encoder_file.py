"""The pretrained encoder that ships with the package, and the refusal of a corrupt or mismatched one."""

import json
import shutil

import numpy as np
import pytest

from rapolicy_ray.envs import EnvConfig, make_env
from rapolicy_ray.policy.config import EncoderConfig, encoder_config, preset
from rapolicy_ray.workflows.pretrain import (SHIPPED_ENCODER, load_pretrained_encoder, sha256, shipped_encoder)
from rapolicy_ray.workflows.readout import READOUT_TASKS, read_readout, readout_path, readout_recipe
from rapolicy_ray.workflows.workflow import ensure_encoder

DEFAULT = preset("default")


def test_the_shipped_encoder_loads_and_is_the_default_presets():
    meta = json.loads((SHIPPED_ENCODER / "encoder.json").read_text())
    # What made it is recorded beside it: the preset's encoder and pretraining config, corpus and checksum.
    assert encoder_config(meta["encoder"]) == DEFAULT.policy.encoder
    assert meta["pretrain"] == json.loads(json.dumps(DEFAULT.pretrain.__dict__))
    assert meta["frames"] > 10_000 and meta["best_step"] > 0
    assert meta["sha256"] == sha256(SHIPPED_ENCODER / "encoder.safetensors")
    assert (SHIPPED_ENCODER / "encoder.safetensors").stat().st_size < 4_000_000  # small enough to ship
    assert shipped_encoder(DEFAULT.policy.encoder) == SHIPPED_ENCODER
    assert shipped_encoder(preset("debug").policy.encoder) is None
    encoder = ensure_encoder(DEFAULT, None, progress=False, log=lambda *_: None)
    env = make_env("plug-charger", EnvConfig(image_size=DEFAULT.policy.encoder.image_size))
    obs, _ = env.reset(seed=3)
    obs2, *_ = env.step(np.array([0, 0, 0.5, 0, 0], np.float32))
    env.close()
    f = encoder.encode([obs, obs2])
    assert f.shape == (2, encoder.feature_dim) and np.isfinite(f).all()
    assert not np.allclose(f[0], f[1])  # the gripper moved: the features see it


def test_the_shipped_readouts_are_the_default_presets_for_this_encoder():
    # An SFT of the default preset loads them instead of gathering 600 expert episodes: each must be fitted by the
    # preset's recipe on these very weights, or it would be refitted (slowly) at every SFT.
    encoder = load_pretrained_encoder(SHIPPED_ENCODER)
    for task in READOUT_TASKS:
        path = readout_path(SHIPPED_ENCODER, task)
        readout, recipe = read_readout(path, encoder, task, 0.005)
        assert recipe == readout_recipe(encoder, task, DEFAULT.policy), f"{path}: rebuild it with `rapolicy " \
            f"pretrain-encoder --preset default --out {SHIPPED_ENCODER} --readouts-only`"
        assert path.stat().st_size < 200_000 and readout.weight.abs().sum() > 0


@pytest.fixture
def copy(tmp_path):
    d = tmp_path / "encoder"
    shutil.copytree(SHIPPED_ENCODER, d)
    return d


def test_a_corrupt_encoder_file_is_refused_with_the_command_that_rebuilds_it(copy):
    weights = copy / "encoder.safetensors"
    data = bytearray(weights.read_bytes())
    data[len(data) // 2] ^= 0xFF
    weights.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="checksum") as e:
        load_pretrained_encoder(copy)
    assert f"rapolicy pretrain-encoder --preset default --out {copy}" in str(e.value)
    # Without a recorded checksum, a truncated file is still refused, named, with the same way out.
    meta = json.loads((copy / "encoder.json").read_text())
    del meta["sha256"]
    (copy / "encoder.json").write_text(json.dumps(meta))
    weights.write_bytes(bytes(data[:1000]))
    with pytest.raises(ValueError, match="cannot be read") as e:
        load_pretrained_encoder(copy)
    assert "rapolicy pretrain-encoder" in str(e.value)


def test_an_encoder_whose_file_does_not_match_its_config_is_refused(copy):
    meta = json.loads((copy / "encoder.json").read_text())
    meta["encoder"]["camera_dim"] = 64
    del meta["sha256"]
    (copy / "encoder.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="shape mismatch") as e:
        load_pretrained_encoder(copy)
    assert "rapolicy pretrain-encoder" in str(e.value)
    with pytest.raises(ValueError, match="the preset wants"):  # a preset that wants another encoder than this
        ensure_encoder(preset("debug"), SHIPPED_ENCODER, progress=False, log=lambda *_: None)


def test_an_encoder_saved_before_strides_existed_reads_as_the_all_stride_2_cnn():
    saved = {"kind": "vision", "image_size": 96, "channels": [16, 32, 64, 64], "camera_dim": 128,
             "language_dim": 64, "separate_cameras": True}
    old = encoder_config(saved)
    assert old.strides is None and old.conv_strides == (2, 2, 2, 2)
    assert encoder_config({**saved, "strides": [2, 2, 1, 1]}).conv_strides == (2, 2, 1, 1)
    with pytest.raises(ValueError, match="one stride per channel"):
        EncoderConfig(channels=(8, 16), strides=(2,))
    # Saved before keypoint_features existed: no keypoints among its features (its feature size stays what it was).
    assert old.keypoint_features == 0 and encoder_config({**saved, "keypoint_features": 9}).keypoint_features == 9
    with pytest.raises(ValueError, match="keypoint_features 17 must be between 0 and the last conv's channels"):
        EncoderConfig(channels=(8, 16), strides=(2, 1), keypoint_features=17)
    # Saved with the removed learnt-temperature switch: off (every encoder saved, the shipped one too) loads as it
    # was; on is refused by name, not silently read with the temperature dropped.
    assert encoder_config({**saved, "learn_temperature": False}) == old
    with pytest.raises(ValueError, match="learnt its soft-argmax temperatures.*rapolicy pretrain-encoder"):
        encoder_config({**saved, "learn_temperature": True})
