"""Demonstrations as Arrow files, and the command line, as a user runs them."""

import json
import os
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pytest
from PIL import Image

from rapolicy_ray.data.demos import column_numpy, read_demos, read_episode, read_meta
from rapolicy_ray.data.record import record_demos
from rapolicy_ray.envs import make_env

RAPOLICY = [sys.executable, "-m", "rapolicy_ray.cli"]


def test_recorded_demos_read_back_and_replay_bit_for_bit(tmp_path):
    out = tmp_path / "demos"
    s = record_demos("stack-blocks", 2, seed=5, out=out, image_size=32, progress=False)
    assert s.episodes == 2
    meta = read_meta(out)
    assert meta["task"] == "stack-blocks" and meta["episodes"] == 2 and meta["chunk_len"] == 10
    table = read_demos(out)
    assert set(table.column("episode_id").to_pylist()) == {0, 1}
    assert all(table.column("success").to_pylist())
    actions = column_numpy(table, "action")
    wrist = column_numpy(table, "wrist_rgb")
    assert actions.shape == (len(table), 5) and actions.dtype == np.float32
    assert wrist.shape == (len(table), 32, 32, 3) and wrist.dtype == np.uint8
    ep0 = table.filter(pa.compute.equal(table.column("episode_id"), 0))
    rewards = ep0.column("reward").to_numpy()
    assert rewards[-1] == 10.0 and rewards[:-1].sum() == 0 and ep0.column("terminated").to_pylist()[-1]

    # Re-executing the recorded actions from the recorded seed reproduces every frame.
    env = make_env("stack-blocks", image_size=32)
    obs, _ = env.reset(seed=int(ep0.column("seed")[0].as_py()))
    frames = column_numpy(ep0, "scene_rgb")
    for t, a in enumerate(column_numpy(ep0, "action")):
        assert np.array_equal(obs["scene_rgb"], frames[t]), f"frame {t} differs"
        obs, *_ = env.step(a)
    env.close()


def test_five_task_demos_cycle_the_prompts(tmp_path):
    record_demos("five-task", 1, seed=0, out=tmp_path, image_size=None, progress=False)
    table = read_demos(tmp_path)
    assert sorted(set(table.column("prompt").to_pylist())) == [0, 1, 2, 3, 4]
    assert "wrist_rgb" not in table.column_names


def test_writer_refuses_a_used_directory_and_keeps_it(tmp_path):
    record_demos("pick-banana", 1, seed=0, out=tmp_path, image_size=None, progress=False)
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(FileExistsError, match="already holds 1 recorded episodes"):
        record_demos("pick-banana", 1, seed=0, out=tmp_path, image_size=None, progress=False)
    assert sorted(os.listdir(tmp_path)) == before
    assert len(read_demos(tmp_path)) > 0


def test_truncated_episode_file_is_named(tmp_path):
    record_demos("pick-banana", 1, seed=0, out=tmp_path, image_size=None, progress=False)
    path = tmp_path / "episode_000000.arrow"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="episode_000000.arrow is not a readable Arrow"):
        read_episode(path)


def test_cli_render_writes_both_cameras(tmp_path):
    r = subprocess.run(RAPOLICY + ["render", "--task", "pick-banana", "--out", str(tmp_path), "--size", "64",
                                   "--no-gif"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    img = np.array(Image.open(tmp_path / "pick-banana.png"))
    assert img.shape == (64, 128, 3)
    scene, wrist = img[:, :64], img[:, 64:]
    assert scene.std() > 10 and wrist.std() > 10 and not np.array_equal(scene, wrist)
    # The banana is in view: yellow pixels in the scene camera.
    yellow = (scene[..., 0] > 200) & (scene[..., 1] > 170) & (scene[..., 2] < 120)
    assert yellow.sum() > 3


def test_cli_demos_records_and_bad_input_is_one_line(tmp_path):
    out = tmp_path / "d"
    r = subprocess.run(RAPOLICY + ["demos", "--task", "plug-charger", "--n", "1", "--out", str(out),
                                   "--image-size", "24", "--quiet"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "meta.json").read_text())["episodes"] == 1
    r = subprocess.run(RAPOLICY + ["demos", "--task", "plug-charge", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Did you mean 'plug-charger'" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run(RAPOLICY + ["demos", "--task", "plug-charger", "--image-size", "0", "--out", str(tmp_path / "y")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "argument --image-size: must be an image side of 16 to 2048 px, got 0" in r.stderr


def test_clean_labels_execute_the_noise_and_record_the_experts_action(tmp_path):
    """DART: the same seeds and noise visit the same states; only the recorded action loses the noise."""
    noisy, clean = tmp_path / "noisy", tmp_path / "clean"
    record_demos("pick-banana", 1, seed=3, out=noisy, noise=0.3, image_size=None, progress=False)
    record_demos("pick-banana", 1, seed=3, out=clean, noise=0.3, clean_labels=True, image_size=None, progress=False)
    a, b = read_demos(noisy), read_demos(clean)
    assert read_meta(clean)["clean_labels"] and not read_meta(noisy)["clean_labels"]
    assert np.array_equal(column_numpy(a, "state"), column_numpy(b, "state"))  # the same executed path
    executed, label = column_numpy(a, "action"), column_numpy(b, "action")
    assert np.array_equal(executed[:, 4], label[:, 4])  # the gripper is never perturbed
    diff = executed[:, :4] - label[:, :4]
    inside = np.abs(executed[:, :4]) < 1.0  # where the noisy action was not clipped, the difference is the noise
    assert 0.2 < diff[inside].std() < 0.4
    with pytest.raises(ValueError, match="pass --noise > 0"):
        record_demos("pick-banana", 1, seed=3, out=tmp_path / "x", clean_labels=True, image_size=None,
                     progress=False)
