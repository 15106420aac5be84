"""Every numeric flag of ``train``, ``sft``, ``eval``, ``demos`` and ``finetune-encoder`` given 0, -1, nan, inf and a
huge value: the command either is refused with exit status 2 and one line (no traceback), or gets to its work with
values that work can use (finite, in range; a train config that is JSON). The work itself (the SFT start, the SFT,
the evaluation, the recording, the fine-tune) is replaced by a check of what reached it: a huge number of trials
is valid, it would only take for ever. The train cases run on the suite's real local Ray (a train command checks
that the cluster can place it); the others are in the fast tier (make test-fast).
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math

import pytest

from rapolicy_ray.cli import main
from rapolicy_ray.core.numbers import MAX_IMAGE_SIZE, MAX_SEED
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy

VALUES = ["0", "-1", "nan", "inf", "1000000000000"]

#: command -> (argv before the flag, its numeric flags)
COMMANDS = {
    "train": (["train", "--task", "plug-charger", "--preset", "debug", "--run-dir", "{tmp}/run"],
              ["--budget-minutes", "--robot-minutes", "--groups", "--learner-workers", "--rollout-actors", "--seed"]),
    "sft": (["sft", "--task", "plug-charger", "--preset", "debug-state", "--run-dir", "{tmp}/sft"],
            ["--demos", "--noise", "--steps", "--trials", "--seed"]),
    "eval": (["eval", "--checkpoint", "{tmp}/plug", "--task", "plug-charger", "--quiet"],
             ["--trials", "--seed", "--flow-steps"]),
    "demos": (["demos", "--task", "plug-charger", "--no-images", "--quiet", "--out", "{tmp}/demos"],
              ["--n", "--seed", "--noise", "--image-size"]),
    "finetune-encoder": (["finetune-encoder", "--task", "plug-charger", "--out", "{tmp}/ft", "--quiet"],
                         ["--episodes", "--steps", "--lr", "--batch", "--seed", "--policy-trials", "--policy-seed",
                          "--policy-weight"]),
}
CASES = [(cmd, flag, v) for cmd, (_, flags) in COMMANDS.items() for flag in flags for v in VALUES]
#: train checks that the cluster can place it: its cases run on the suite's local Ray; the others need none.
TRAIN_CASES, OTHER_CASES = [c for c in CASES if c[0] == "train"], [c for c in CASES if c[0] != "train"]


class Accepted(Exception):
    """Raised in place of a command's work: the flags passed every check and reached it."""


def _count(v) -> bool:
    return v is None or (isinstance(v, int) and v >= 1)


def _seed(v) -> bool:
    return v is None or (isinstance(v, int) and 0 <= v <= MAX_SEED)


def _scale(v) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v) and v >= 0


def accept_train(cfg, task, run, *args, **kwargs):
    json.dumps(dataclasses.asdict(cfg), allow_nan=False)  # the run record a resume reads back is JSON
    assert _seed(cfg.seed) and cfg.learner_workers >= 1 and cfg.rollout_actors >= 1, cfg
    raise Accepted


def accept_sft(task, chosen, run_dir, *, demos=None, trials=None, noise=0.0, **kwargs):
    assert _count(demos) and _count(trials) and _scale(noise), (demos, trials, noise)
    assert _count(chosen.sft.steps) and _seed(chosen.sft.seed), chosen.sft
    raise Accepted


def accept_eval(policy, task, trials, *, seed=None, steps=None, **kwargs):
    assert _count(trials) and _seed(seed) and _count(steps), (trials, seed, steps)
    raise Accepted


def accept_demos(task, n, seed, out, *, noise=0.0, image_size=96, **kwargs):
    assert _count(n) and _seed(seed) and _scale(noise), (n, seed, noise)
    assert image_size is None or 16 <= image_size <= MAX_IMAGE_SIZE, image_size
    raise Accepted


def accept_finetune(task, out, cfg, **kwargs):
    assert all(_count(v) for v in (cfg.episodes, cfg.steps, cfg.batch, cfg.policy_trials, cfg.policy_weight)), cfg
    assert _seed(cfg.seed) and _seed(cfg.policy_seed) and _scale(cfg.lr) and cfg.lr > 0, cfg
    raise Accepted


@pytest.fixture(scope="module")
def where(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("cli_numbers")
    Policy.build("plug-charger", 5, preset("debug-state").policy, state_dim=10).save(tmp / "plug")
    return str(tmp)


@pytest.fixture
def accepting(monkeypatch):
    import rapolicy_ray.data.record
    import rapolicy_ray.experiment.job
    import rapolicy_ray.workflows.evaluate
    import rapolicy_ray.workflows.finetune_encoder
    import rapolicy_ray.workflows.workflow

    monkeypatch.setattr(rapolicy_ray.experiment.job, "sft_start", accept_train)
    monkeypatch.setattr(rapolicy_ray.workflows.workflow, "run_sft", accept_sft)
    monkeypatch.setattr(rapolicy_ray.workflows.evaluate, "evaluate", accept_eval)
    monkeypatch.setattr(rapolicy_ray.data.record, "record_demos", accept_demos)
    monkeypatch.setattr(rapolicy_ray.workflows.finetune_encoder, "finetune_encoder", accept_finetune)


@pytest.mark.parametrize("command,flag,value", TRAIN_CASES, ids=[f"{c}{f}={v}" for c, f, v in TRAIN_CASES])
def test_a_numeric_train_flag_runs_or_is_refused_in_one_line(command, flag, value, where, accepting, ray_local):
    test_a_numeric_flag_runs_or_is_refused_in_one_line(command, flag, value, where, accepting)


@pytest.mark.parametrize("command,flag,value", OTHER_CASES, ids=[f"{c}{f}={v}" for c, f, v in OTHER_CASES])
def test_a_numeric_flag_runs_or_is_refused_in_one_line(command, flag, value, where, accepting):
    head, _ = COMMANDS[command]
    argv = [a.format(tmp=where) for a in head] + [flag, value]
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err):
            rc = main(argv)
    except Accepted:
        return
    lines = err.getvalue().strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "Traceback" not in lines[0], (rc, err.getvalue())
    assert lines[0].startswith(f"rapolicy {command}: error: "), lines


def test_the_sweep_covers_refusals_and_acceptances(where, accepting):
    """The sweep is not vacuous: 0 Euler steps are refused, a huge number of trials accepted."""
    head, _ = COMMANDS["eval"]
    with contextlib.redirect_stderr(io.StringIO()):
        assert main([a.format(tmp=where) for a in head] + ["--flow-steps", "0"]) == 2
    with pytest.raises(Accepted):
        main([a.format(tmp=where) for a in head] + ["--trials", "1000000000000"])
