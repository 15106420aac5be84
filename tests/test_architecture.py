"""The import contract of docs/ARCHITECTURE.md, checked by import-linter (pyproject's [tool.importlinter]).

The second test copies the package, adds one deliberately wrong import and
shows the same command failing on it: the check is live, not a formality.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = Path(sys.executable).with_name("lint-imports")


def lint(cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(cwd)}  # the copy under test before the installed package
    return subprocess.run([str(LINT), "--no-cache", "--config", str(cwd / "pyproject.toml")], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_the_package_keeps_every_import_contract():
    out = lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "0 broken" in out.stdout


WRONG = [
    # (where the scratch module goes, its import, the contract it breaks)
    ("policy", "from ..envs import make_env", "The model knows no simulator, Ray or MLflow"),
    ("replay", "from ..learner.learner import Learner", "Each folder imports only the folders below it"),
    ("method", "import ray", "Only the distributed layer imports Ray"),
    ("learner", "import mlflow", "Only the experiment and analysis layers import MLflow"),
]


@pytest.mark.parametrize("folder,line,contract", WRONG, ids=[w[0] for w in WRONG])
def test_a_deliberately_wrong_import_breaks_the_contract(tmp_path, folder, line, contract):
    shutil.copytree(ROOT / "rapolicy_ray", tmp_path / "rapolicy_ray", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    (tmp_path / "rapolicy_ray" / folder / "scratch_wrong.py").write_text(f"{line}  # deliberately wrong\n")
    out = lint(tmp_path)
    assert out.returncode != 0
    broken = out.stdout[out.stdout.index("Broken contracts"):]
    assert contract in broken
    assert f"rapolicy_ray.{folder}.scratch_wrong" in broken


def test_a_users_robot_teleop_and_vla_train_through_the_same_learner_on_ray(ray_local, tmp_path):
    """--env, --operator and --policy-class by MODULE:NAME: a second policy class, not the framework's."""
    import mlflow

    from rapolicy_ray.cli import build_parser, train_config_from_args
    from rapolicy_ray.envs import make_env
    from rapolicy_ray.experiment.job import train
    from tests.user_parts import TinyVLA

    env = make_env("plug-charger", render=False)
    start = TinyVLA("plug-charger", env.observation_space["state"].shape[0], env.task.chunk_len, seed=3)
    start.save(tmp_path / "start")
    args = build_parser().parse_args([
        # 6 groups are the budget; the wall-clock one (the debug preset's 3 minutes) only a backstop: on a loaded
        # machine the learner's workers started late and a 3-minute budget ended at 0 groups.
        "train", "--task", "plug-charger", "--preset", "debug", "--groups", "6", "--budget-minutes", "12",
        "--env", "tests.user_parts:make_robot", "--operator", "tests.user_parts:make_operator",
        "--policy-class", "tests.user_parts:TinyVLA"])
    cfg = train_config_from_args(args)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    s = train(cfg, tmp_path / "run", sft_checkpoint=tmp_path / "start", mlflow_uri=uri, experiment="byo",
              progress=False, log=lambda *a: None)
    assert s["groups"] == 6 and s["episodes"] > 0
    # The learner trained the user's actor: the final checkpoint is the user's format, with other weights.
    final = TinyVLA.load(s["final_policy"], task="plug-charger")
    moved = max((a - b).abs().max().item() for a, b in zip(final.actor.state_dict().values(),
                                                              start.actor.state_dict().values()))
    assert moved > 1e-4
    assert [v for v in s["policy_versions_used"] if v > 0]  # the rollout acted with published weights
    # The user's operator took over (every fourth decision), and the periodic evaluation ran the user's class.
    client = mlflow.tracking.MlflowClient(uri)
    share = [m.value for m in client.get_metric_history(s["mlflow_run_id"], "operator/step_share")]
    assert share and max(share) > 0
    assert s["periodic_eval"] and all(p["version"] > 0 for p in s["periodic_eval"])
    params = client.get_run(s["mlflow_run_id"]).data.params
    assert params["factories.policy"] == "tests.user_parts:TinyVLA"
    # `rapolicy eval` reads the user's checkpoint through the same class and robot factory.
    from rapolicy_ray.cli import main

    assert main(["eval", "--checkpoint", str(s["final_policy"]), "--task", "plug-charger", "--trials", "2",
                 "--quiet", "--env", "tests.user_parts:make_robot", "--policy-class", "tests.user_parts:TinyVLA"]) == 0
    assert main(["eval", "--checkpoint", str(s["final_policy"]), "--task", "plug-charger", "--trials", "1",
                 "--quiet"]) == 2  # the framework's own Policy class refuses the user's format


def test_an_sft_start_is_evaluated_on_the_users_robot(tmp_path):
    """``run_sft`` (SFT from scratch inside ``rapolicy train``) takes the run's robot from the Builder."""
    from rapolicy_ray.config.builder import Builder, Factories
    from rapolicy_ray.config.train_config import TrainConfig
    from rapolicy_ray.policy.config import preset
    from rapolicy_ray.workflows.workflow import run_sft
    from tests.user_parts import UserRobot

    build = Builder(TrainConfig(factories=Factories(env="tests.user_parts:make_robot")))
    UserRobot.resets = 0
    _, result = run_sft("plug-charger", preset("debug-state"), tmp_path / "sft", demos=2, trials=3, progress=False,
                        log=lambda *a: None, make_env=build.env)
    assert result.trials == 3 and UserRobot.resets == 3  # every evaluation trial ran on the user's robot
