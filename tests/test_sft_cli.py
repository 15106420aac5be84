"""``rapolicy sft`` and ``rapolicy eval`` end to end on the debug preset, as a user runs them."""

import json
import subprocess
import sys

import pytest

RAPOLICY = [sys.executable, "-m", "rapolicy_ray.cli"]


def run(*args, timeout=240):
    return subprocess.run(RAPOLICY + list(args), capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow  # a training run or its own Ray head: the whole suite, not make test-fast
def test_sft_then_eval_on_the_debug_preset(tmp_path):
    run_dir = tmp_path / "sft" / "stack-blocks"
    r = run("sft", "--task", "stack-blocks", "--preset", "debug", "--demos", "2", "--run-dir", str(run_dir),
            "--encoder", str(tmp_path / "encoder"), "--trials", "2", "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "pretraining the encoder" in r.stdout and "| stack-blocks |" in r.stdout
    summary = json.loads((run_dir / "sft.json").read_text())
    assert summary["mse_after"] < summary["mse_before"] and summary["eval"]["trials"] == 2
    assert (tmp_path / "encoder" / "encoder.safetensors").exists()
    # Pretraining kept the weights of its best held-out step, and recorded the curve and their checksum.
    meta = json.loads((tmp_path / "encoder" / "encoder.json").read_text())
    assert [s for s, _ in meta["val_mse"]] == [20, 40, 60] and meta["val_frames"] > 0
    assert meta["best_val_mse"] == min(v for _, v in meta["val_mse"])
    assert meta["best_step"] == next(s for s, v in meta["val_mse"] if v == meta["best_val_mse"])
    assert len(meta["sha256"]) == 64
    assert (run_dir / "policy" / "actor.safetensors").exists()

    # A second task reuses the pretrained encoder instead of training another; --seed is the SFT's own seed.
    r = run("sft", "--task", "pick-banana", "--preset", "debug", "--demos", "1", "--run-dir",
            str(tmp_path / "sft" / "pick-banana"), "--encoder", str(tmp_path / "encoder"), "--trials", "1", "--quiet",
            "--seed", "3", "--set", "policy.actor.hidden=48", "--set", "sft.steps=40")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "reusing the pretrained encoder" in r.stdout
    assert summary["sft"]["seed"] == 0
    banana = json.loads((tmp_path / "sft" / "pick-banana" / "sft.json").read_text())
    assert banana["sft"]["seed"] == 3 and banana["sft"]["steps"] == 40
    saved = json.loads((tmp_path / "sft" / "pick-banana" / "policy" / "config.json").read_text())
    assert saved["policy"]["actor"]["hidden"] == 48

    r = run("eval", "--checkpoint", str(run_dir / "policy"), "--task", "stack-blocks", "--trials", "1", "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "stack the yellow block on top of the green block" in r.stdout and "/1 (" in r.stdout
    # On seeds of the user's own, with the interval beside the rate.
    r = run("eval", "--checkpoint", str(run_dir / "policy"), "--task", "stack-blocks", "--trials", "2", "--seed", "77",
            "--quiet")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "/2 (" in r.stdout and "95% CI" in r.stdout

    r = run("eval", "--checkpoint", str(run_dir / "policy"), "--task", "pick-banana", "--trials", "1")
    assert r.returncode == 2 and "is for task 'stack-blocks', not 'pick-banana'" in r.stderr
    assert "Traceback" not in r.stderr


def test_bad_preset_and_missing_checkpoint_are_one_line(tmp_path):
    r = run("sft", "--task", "stack-blocks", "--preset", "debugg", "--run-dir", str(tmp_path))
    assert r.returncode == 2 and "Did you mean 'debug'" in r.stderr and "Traceback" not in r.stderr
    r = run("sft", "--task", "stack-blocks", "--preset", "debug", "--set", "policy.actor.hiden=8", "--run-dir",
            str(tmp_path))
    assert r.returncode == 2 and "Did you mean 'hidden'" in r.stderr and "Traceback" not in r.stderr
    r = run("eval", "--checkpoint", str(tmp_path / "nothing"), "--task", "stack-blocks")
    assert r.returncode == 2 and "config.json is missing" in r.stderr
