"""``rapolicy finetune-encoder`` (workflows/finetune_encoder.py) on real MuJoCo frames and the shipped encoder: a tiny
fine-tune writes an encoder directory and read-out that ``rapolicy sft --encoder`` takes as they are."""

import dataclasses
import json
import re

import numpy as np
import pytest
import torch

from rapolicy_ray.cli import main
from rapolicy_ray.envs import TASKS
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy, with_readout
from rapolicy_ray.workflows.finetune_encoder import FinetuneConfig, readout_config
from rapolicy_ray.workflows.pretrain import SHIPPED_ENCODER, load_pretrained_encoder
from rapolicy_ray.workflows.readout import fit_state_readout, read_readout, readout_path, readout_recipe

TASK = "plug-charger"
EPISODES = 8  # with the 6 check episodes and 60 steps: a kept step past 0 (the heads start untrained)


@pytest.fixture(scope="module")
def finetuned(tmp_path_factory):
    """A fine-tune of 60 steps on 8 expert episodes and 2 of a vision policy's own (x 2), through the CLI."""
    tmp = tmp_path_factory.mktemp("finetune")
    config = dataclasses.replace(preset("default").policy, state_readout=None)  # a vision policy, 96 px frames
    own = Policy.build(TASK, TASKS[TASK]().chunk_len, config, encoder=load_pretrained_encoder(SHIPPED_ENCODER),
                       state_dim=TASKS[TASK].state_dim).save(tmp / "own-policy")
    out = tmp / "encoder"
    argv = ["finetune-encoder", "--task", TASK, "--out", str(out), "--episodes", str(EPISODES), "--steps", "60",
            "--batch", "32", "--policy-dir", str(own), "--policy-trials", "2", "--policy-weight", "2", "--quiet"]
    return tmp, out, argv


def run(argv, capsys):
    rc = main(argv)
    captured = capsys.readouterr()
    assert rc == 0, captured.err[-2000:]
    return captured.out


def test_the_finetuned_encoder_and_its_readout_are_what_an_sft_uses(finetuned, capsys):
    tmp, out, argv = finetuned
    log = run(argv, capsys)
    assert "own-policy's own decisions, x 2" in log and f"--set policy.readout_episodes={EPISODES}" in log, log
    meta = json.loads((out / "encoder.json").read_text())
    assert meta["finetune"]["episodes"] == EPISODES and meta["finetune"]["policy_weight"] == 2
    assert meta["best_step"] == 60 and np.isfinite(meta["best_val_mse"]), meta  # a trained step kept, not step 0

    # The CNNs moved; the language pooling and the camera embedding are the shipped encoder's to the bit.
    encoder, shipped = load_pretrained_encoder(out), load_pretrained_encoder(SHIPPED_ENCODER)
    assert encoder.config == shipped.config == preset("default").policy.encoder
    new, old = encoder.state_dict(), shipped.state_dict()
    moved = {k for k in old if not torch.equal(new[k], old[k])}
    assert any(k.startswith("wrist.") for k in moved) and any(k.startswith("scene.") for k in moved), moved
    assert all(k.startswith(("wrist.", "scene.")) for k in moved), moved

    # The read-out sits where an SFT looks, under the recipe it was fitted by: the default preset's on the 8
    # episodes, keyed by the saved weights; the same fit fit_state_readout makes of those episodes.
    path = readout_path(out, TASK)
    kept, recipe = read_readout(path, encoder, TASK, 0.005)
    config = readout_config(EPISODES)
    assert recipe == readout_recipe(encoder, TASK, config) and recipe["episodes"] == str(EPISODES)
    refit = with_readout(encoder, TASK, TASKS[TASK].state_dim, config)
    fit_state_readout(refit, TASK, config, log=lambda *_: None)
    fitted = refit.readout.state_dict()
    assert all(torch.allclose(t.double(), fitted[k].double(), atol=1e-5) for k, t in kept.state_dict().items())

    # An SFT of that recipe on this encoder loads the kept read-out (no refit: the file is untouched) and its
    # checkpoint carries the fine-tuned CNNs.
    before = path.read_bytes()
    log = run(["sft", "--task", TASK, "--encoder", str(out), "--demos", "1", "--steps", "5", "--trials", "1",
               "--set", f"policy.readout_episodes={EPISODES}", "--run-dir", str(tmp / "sft"), "--quiet"], capsys)
    assert f"reusing the pretrained encoder in {out}" in log and f"state read-out: the one {path} keeps" in log, log
    assert path.read_bytes() == before
    policy = Policy.load(tmp / "sft" / "policy", task=TASK)
    assert all(torch.equal(t, new[k]) for k, t in policy.encoder.base.state_dict().items())


def test_the_help_names_the_defaults_the_command_runs(capsys):
    """The parser holds no defaults (it imports no torch): the help's "(default X)" must be FinetuneConfig's."""
    assert main(["finetune-encoder", "--help"]) == 0
    options = " ".join(capsys.readouterr().out.split()).split("options:")[1]
    defaults = FinetuneConfig()
    for name in ("episodes", "steps", "lr", "batch", "seed", "policy_trials", "policy_seed", "policy_weight"):
        flag = "--" + name.replace("_", "-")
        stated = re.search(rf"{flag} {name.upper()} [^()]*\(default ([^)]+)\)", options)
        assert stated and float(stated.group(1)) == getattr(defaults, name), (flag, stated)


def test_the_shipped_encoder_is_never_the_output(capsys):
    before = {p.name: p.stat().st_mtime_ns for p in SHIPPED_ENCODER.rglob("*")}
    assert main(["finetune-encoder", "--task", TASK, "--out", str(SHIPPED_ENCODER), "--steps", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "is the encoder shipped with the package" in err, err
    assert {p.name: p.stat().st_mtime_ns for p in SHIPPED_ENCODER.rglob("*")} == before
