"""``rapolicy values``: the learned V(s_t) along real MuJoCo rollouts (state-only envs, no Ray, seconds).

A fake run directory is laid out as a real one: ``final_policy/`` and
``ray_results/learner/checkpoint_*/learner.pt`` holding a Learner's
``state_dict()`` as train_loop saves it. The critic has non-default sizes and a
shifted V head, so a loader that guessed the sizes or built a fresh critic
would fail these tests.
"""

from __future__ import annotations

import contextlib
import copy
import csv
import io
import json
import math
import os

import numpy as np
import pytest
import torch

from rapolicy_ray.cli import main
from rapolicy_ray.envs import PROPRIO_DIM, make_env
from rapolicy_ray.policy.critic import CriticConfig
from rapolicy_ray.learner.learner import Learner, LearnerConfig
from rapolicy_ray.policy.config import preset
from rapolicy_ray.workflows.evaluate import EVAL_SEED, evaluate
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.analysis.checkpoints import critic_config, load
from rapolicy_ray.analysis.disturbance import Disturbance, disturb
from rapolicy_ray.analysis.values import run_values
from tests.user_parts import UserRobot

#: task -> (chunk length, privileged state size)
TASKS = {"plug-charger": (5, 10), "pick-banana": (10, 9)}
SIZES = CriticConfig(hidden=24, chunk_hidden=12)


def save_learner(run, policy: Policy, name: str, v_bias: float, seed: int = 5, state_dim: int | None = None):
    """A learner.pt under ``run/ray_results/learner/<name>/``, as train_loop._report writes it; returns (path, learner).

    Its actor is the policy's, moved by ``v_bias / 10`` (an actor that learned since the policy was saved).
    """
    if state_dim is not None:  # a learner of another policy shape (the mismatch case)
        policy = Policy.build(policy.task, policy.chunk_len, preset("debug-state").policy, state_dim=state_dim)
    actor = copy.deepcopy(policy.actor)
    learner = Learner(actor, policy.feature_dim, PROPRIO_DIM, LearnerConfig(critic=SIZES), seed=seed)
    with torch.no_grad():
        learner.critic.v_head[-1].bias += v_bias  # a critic no fresh initialisation reproduces
        for p in actor.parameters():
            p += v_bias / 10
    d = run / "ray_results" / "learner" / name
    d.mkdir(parents=True)
    torch.save({**learner.state_dict(), "mlflow_run_id": None}, d / "learner.pt")
    return d / "learner.pt", learner


def make_run(tmp, task: str):
    """A run dir with final_policy/ and one checkpoint; returns (run dir, policy, learner)."""
    chunk, state_dim = TASKS[task]
    run = tmp / f"run-{task}"
    policy = Policy.build(task, chunk, preset("debug-state").policy, state_dim=state_dim, seed=3)
    policy.save(run / "final_policy")
    _, learner = save_learner(run, policy, "checkpoint_2026-12-14_04-00-00.000000", v_bias=3.0)
    return run, policy, learner


def run_cli(argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main([str(a) for a in argv])
    return rc, out.getvalue(), err.getvalue().strip()


@pytest.fixture(scope="module")
def banana(tmp_path_factory):
    """One run of ``run_values`` with a disturbance, shared by the tests that read its outputs."""
    run, policy, learner = make_run(tmp_path_factory.mktemp("values"), "pick-banana")
    d = Disturbance(at=1, shift=(0.05, -0.07))
    result = run_values(run, "pick-banana", rollouts=2, disturbance=d, out=run / "out", log=None)
    return run, policy, learner, d, result


def test_figure_and_series_are_written_one_entry_per_decision(banana):
    _, policy, _, _, result = banana
    assert result.figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    series = json.loads(result.series_json.read_text())
    rows = list(csv.DictReader(result.series_csv.open()))
    assert [r["mode"] for r in series["rollouts"]] == ["undisturbed"] * 2 + ["disturbed"] * 2
    # The undisturbed rollouts are rapolicy eval's first trials: same episodes, so the same decision counts.
    ev = evaluate(policy, "pick-banana", 2, seed=EVAL_SEED, progress=False)
    for r, length in zip(result.undisturbed, ev.episode_lengths):
        assert r.decisions == math.ceil(length / policy.chunk_len)
    for r, rec in zip(result.undisturbed + result.disturbed, series["rollouts"]):
        assert rec["decisions"] == r.decisions == len(rec["values"]) == len(rec["steps"]) == len(r.features)
        assert rec["steps"] == list(range(0, policy.chunk_len * r.decisions, policy.chunk_len))
        mine = [x for x in rows if x["mode"] == rec["mode"] and int(x["seed"]) == r.seed]
        assert [int(x["decision"]) for x in mine] == list(range(r.decisions))
        np.testing.assert_allclose([float(x["value"]) for x in mine], r.values, rtol=1e-5)
    assert series["value"].startswith("online critic")


def test_values_are_this_checkpoints_critic_on_the_recorded_states(banana):
    _, _, learner, _, result = banana
    for r in result.undisturbed + result.disturbed:
        with torch.no_grad():
            direct = learner.critic.v(torch.as_tensor(r.features), torch.as_tensor(r.proprio)).numpy()
        np.testing.assert_allclose(r.values, direct, rtol=1e-5, atol=1e-5)
        assert np.ptp(r.values) > 0  # the states differ, so must the values
    # The features are the states the env showed (state encoder): the plot is along these rollouts.
    r = result.undisturbed[0]
    env = make_env("pick-banana", render=False)
    obs, _ = env.reset(seed=r.seed)
    np.testing.assert_allclose(r.features[0], obs["state"])
    env.close()


def test_the_disturbance_moves_the_object_and_is_marked(banana, monkeypatch):
    _, _, _, d, result = banana
    for plain, knocked in zip(result.undisturbed, result.disturbed):
        (e,) = knocked.events
        assert e.decision == d.at and e.object == "banana" and not e.released
        moved = np.subtract(e.xy_after, e.xy_before)
        np.testing.assert_allclose(np.abs(moved), np.abs(d.shift), atol=1e-6)
        # V(s_t) at the disturbance is taken after it: the state shows the banana at its new place.
        np.testing.assert_allclose(knocked.features[d.at][:2], e.xy_after, atol=1e-5)
        # Same seed: identical until the disturbance, different from it on.
        np.testing.assert_allclose(knocked.values[:d.at], plain.values[:d.at], rtol=1e-6)
        assert abs(knocked.values[d.at] - plain.values[d.at]) > 1e-4
    rows = [r for r in csv.DictReader(result.series_csv.open()) if r["disturbed_here"] == "1"]
    assert [(r["mode"], int(r["decision"])) for r in rows] == [("disturbed", d.at)] * 2
    # The figure marks each disturbance on the right-hand panel.
    import matplotlib.axes

    from rapolicy_ray.analysis.value_figure import plot_values

    marks = []
    original = matplotlib.axes.Axes.axvline
    monkeypatch.setattr(matplotlib.axes.Axes, "axvline",
                        lambda ax, x=0, *a, **k: marks.append((ax, x)) or original(ax, x, *a, **k))
    plot_values(result.undisturbed, result.disturbed, result.figure.parent / "again.png", "t")
    assert [x for _, x in marks] == [d.at, d.at]
    assert all(ax.get_title().startswith("disturbed") for ax, _ in marks)


def test_a_held_charger_is_knocked_out_of_the_hand(tmp_path):
    env = make_env("plug-charger", render=False)
    env.reset(seed=EVAL_SEED)
    assert env.sim.grasped("charger")
    e = disturb(env, Disturbance(at=0, shift=(0.05, 0.06)), 0)
    assert e.released and not env.sim.grasped("charger")
    assert env.sim.opening > 0.08  # pulled out of the hand: the fingers are open, as the policy then sees them
    for _ in range(5):  # the next commands close the fingers on nothing; the charger stays where it was put
        env.step(np.array([0.0, 0.0, 0.0, 0.0, 1.0]))
    xy = env.sim.pos("charger")[:2]
    assert np.linalg.norm(xy - np.array(e.xy_before)) > 0.07
    np.testing.assert_allclose(xy, e.xy_after, atol=0.01)  # it stays where it was put: on the table, upright
    assert env.sim.pos("charger")[2] < 0.06
    env.close()


def test_the_newest_checkpoint_is_loaded_with_sizes_from_its_tensors(tmp_path):
    run, policy, _ = make_run(tmp_path, "plug-charger")
    pt, newer = save_learner(run, policy, "checkpoint_2026-12-14_05-00-00.000000", v_bias=-2.0, seed=9)
    os.utime(pt, (pt.stat().st_mtime + 60,) * 2)
    loaded = load(run, "plug-charger")
    assert loaded.checkpoint == pt and loaded.policy_dir == run / "final_policy"
    assert critic_config(torch.load(pt, weights_only=True)["critic"]) == SIZES
    for k, v in newer.critic.state_dict().items():
        torch.testing.assert_close(loaded.critic.state_dict()[k], v)
    # The actor acting is the checkpoint's, not final_policy's, unless asked.
    torch.testing.assert_close(loaded.policy.actor.state_dict(), newer.actor.state_dict())
    own = load(run, "plug-charger", policy_actor=True).policy.actor.state_dict()
    torch.testing.assert_close(own, policy.actor.state_dict())
    assert not torch.equal(own["cond.0.weight"], newer.actor.state_dict()["cond.0.weight"])


def test_cli_makes_the_figure_with_a_disturbance(tmp_path):
    run, _, _ = make_run(tmp_path, "plug-charger")
    rc, out, err = run_cli(["values", "--checkpoint", run, "--task", "plug-charger", "--rollouts", 1, "--disturb",
                            "--disturb-at", 0, "--quiet"])
    assert rc == 0, err
    assert out.split() == [str(run / "values" / n) for n in ("values.png", "values.json", "values.csv")]
    series = json.loads((run / "values" / "values.json").read_text())
    assert [r["events"][0]["released"] for r in series["rollouts"] if r["mode"] == "disturbed"] == [True]


def _bad_target(tmp, case: str, policy: Policy):
    """(--checkpoint, pass --policy) of each bad case."""
    if case == "no checkpoint":
        (tmp / "empty-run").mkdir()
        return tmp / "empty-run", True
    if case == "no such path":
        return tmp / "nowhere", True
    if case == "critic of another policy":
        return save_learner(tmp / "other", policy, "checkpoint_x", 0.0, state_dim=12)[0], True
    if case == "unreadable file":
        (tmp / "learner.pt").write_bytes(b"half a checkpoint")
        return tmp / "learner.pt", True
    pt, _ = save_learner(tmp / "other", policy, "checkpoint_x", 0.0)
    return pt.rename(tmp / "learner.pt"), False  # "outside a run": no run dir, no --policy


BAD = {"no checkpoint": ["no learner.pt under", "empty-run", "pass a run"],
       "no such path": ["nowhere", "does not exist"],
       "critic of another policy": ["takes 23 state inputs", "gives 10 + 11", "pass --policy"],
       "unreadable file": ["learner.pt cannot be read", "older learner.pt"],
       "outside a run": ["not inside a run directory", "pass --policy"]}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_checkpoint_is_one_line_with_status_2(tmp_path, case):
    run, policy, _ = make_run(tmp_path, "plug-charger")
    target, with_policy = _bad_target(tmp_path, case, policy)
    argv = ["values", "--checkpoint", target, "--task", "plug-charger"]
    rc, _, err = run_cli(argv + (["--policy", run / "final_policy"] if with_policy else []))
    assert rc == 2, err
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for f in BAD[case]:
        assert f in err, (f, err)
    assert not any(p.name == "values" for p in tmp_path.rglob("*"))  # nothing written


def test_the_figure_runs_on_a_users_robot_and_refuses_to_disturb_it(tmp_path):
    run, _, _ = make_run(tmp_path, "plug-charger")
    sim = run_values(run, "plug-charger", rollouts=2, out=tmp_path / "sim", log=None)
    UserRobot.resets = 0
    user = run_values(run, "plug-charger", rollouts=2, out=tmp_path / "user", env="tests.user_parts:make_robot",
                      log=None)
    assert UserRobot.resets == 2  # the figure's rollouts ran on the robot the factory made
    # The same simulation behind the user's protocol: the same episodes, the same values.
    for a, b in zip(sim.undisturbed, user.undisturbed):
        np.testing.assert_allclose(a.values, b.values, rtol=1e-6)
    rc, _, err = run_cli(["values", "--checkpoint", run, "--task", "plug-charger", "--rollouts", 1, "--disturb",
                          "--env", "tests.user_parts:make_robot", "--out", tmp_path / "knocked", "--quiet"])
    assert rc == 2 and "drop --disturb" in err and "UserRobot" in err, err
    assert UserRobot.resets == 2 and not (tmp_path / "knocked").exists()  # refused before any rollout


def test_the_figure_reads_a_users_vla_through_its_class(tmp_path):
    """A run of the user's policy class (tests/user_parts.py): critic and actor from its learner.pt, the policy
    read by ``--policy-class``; the framework's class refuses the user's format."""
    from tests.user_parts import TinyVLA

    chunk, state_dim = TASKS["plug-charger"]
    run = tmp_path / "run"
    vla = TinyVLA("plug-charger", state_dim, chunk, seed=2)
    vla.save(run / "final_policy")
    learner = Learner(copy.deepcopy(vla.actor), vla.feature_dim, PROPRIO_DIM, LearnerConfig(critic=SIZES), seed=1)
    with torch.no_grad():
        learner.critic.v_head[-1].bias += 4.0
    d = run / "ray_results" / "learner" / "checkpoint_0"
    d.mkdir(parents=True)
    torch.save({**learner.state_dict(), "mlflow_run_id": None}, d / "learner.pt")
    out = run_values(run, "plug-charger", rollouts=1, out=tmp_path / "out", policy_class="tests.user_parts:TinyVLA",
                     env="tests.user_parts:make_robot", log=None)
    assert isinstance(out.loaded.policy, TinyVLA) and out.figure.exists()
    r = out.undisturbed[0]
    with torch.no_grad():
        want = learner.critic.v(torch.as_tensor(r.features), torch.as_tensor(r.proprio)).numpy()
    np.testing.assert_allclose(r.values, want, rtol=1e-5)  # the checkpoint's critic on the user's features
    rc, _, err = run_cli(["values", "--checkpoint", run, "--task", "plug-charger", "--rollouts", 1, "--quiet"])
    assert rc == 2 and "final_policy is not a policy checkpoint" in err, err  # the framework's Policy refuses it
