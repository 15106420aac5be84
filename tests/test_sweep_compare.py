"""Sweeps (every cell its own MLflow run, failures recorded, re-runs skip finished cells) and ``rapolicy compare``."""

import importlib.util
import time
from pathlib import Path

import mlflow
import numpy as np
import pytest
from mlflow.entities import Metric
from mlflow.tracking import MlflowClient

from rapolicy_ray.cli import build_parser, main
from rapolicy_ray.experiment.compare import compare, mean_over_seeds, ordered, smoothed_rate, success_cell
from rapolicy_ray.experiment.sweep import run_sweep, sweep_id_for
from rapolicy_ray.experiment.sweep_args import sweep_config_from_args
from rapolicy_ray.experiment.tracking import sqlite_uri

ROOT = Path(__file__).resolve().parents[1]


def quiet(*_):
    pass


def sweep_args(*argv):
    return sweep_config_from_args(build_parser().parse_args(["sweep", *argv, "--quiet"]))


def runs_of(uri, experiment):
    mlflow.set_tracking_uri(uri)
    return mlflow.search_runs(experiment_names=[experiment])


@pytest.fixture(scope="module")
def sft_ckpt(tmp_path_factory):
    """A debug-state SFT start of pick-banana, made once for the tests that take it as given."""
    from rapolicy_ray.policy.config import preset
    from rapolicy_ray.workflows.workflow import run_sft

    ckpt, _ = run_sft("pick-banana", preset("debug-state"), tmp_path_factory.mktemp("sft") / "pick-banana",
                      demos=2, trials=3, progress=False, log=quiet)
    return ckpt


# -- sweep ---------------------------------------------------------------------------------------------------


def test_sweep_cells_are_mlflow_runs_and_a_rerun_skips_the_finished_ones(ray_local, tmp_path):
    root = tmp_path / "root"
    cfg = sweep_args("--tasks", "pick-banana", "--variants", "rapolicy,sequential", "--seeds", "0",
                     "--preset", "debug", "--groups", "4", "--experiment", "sw", "--run-root", str(root))
    lines = []
    out = run_sweep(cfg, log=lines.append)
    assert sorted(out["finished"]) == ["pick-banana/rapolicy/seed0", "pick-banana/sequential/seed0"], out
    assert not out["failed"] and not out["skipped"]
    uri = sqlite_uri(root)
    runs = runs_of(uri, "sw")
    assert len(runs) == 2 and set(runs["status"]) == {"FINISHED"}
    assert set(runs["tags.sweep_id"]) == {sweep_id_for("sw")} and set(runs["tags.task"]) == {"pick-banana"}
    assert set(runs["tags.variant"]) == {"rapolicy", "sequential"} and set(runs["tags.seed"]) == {"0"}
    assert set(runs["tags.mode"]) == {"concurrent", "sequential"}
    # One SFT start for the task, made under the run root, shared by both variants.
    assert set(runs["params.sft_checkpoint"]) == {str(root / "sft" / "pick-banana" / "policy")}
    assert sum("making the SFT start of pick-banana" in line for line in lines) == 1
    client = MlflowClient(uri)
    for rid in runs["run_id"]:
        for key in ("rollout/success_rate", "robot_time/rollout/intervention_rate", "time/group_s",
                    "eval/success_rate", "eval/successes", "eval/sft_successes"):
            assert client.get_metric_history(rid, key), key
    assert (runs["params.budget.groups"] == "4").all()
    # Artefacts beside mlflow.db under the run root (not ./mlruns of whatever the working directory is).
    for rid in runs["run_id"]:
        assert {"eval.md", "summary.json", "rollout_curves.png"} <= {a.path for a in client.list_artifacts(rid)}
    assert len(list((root / "artifacts").rglob("summary.json"))) == 2

    lines.clear()
    again = run_sweep(cfg, log=lines.append)
    assert sorted(again["skipped"]) == sorted(out["finished"]) and not again["finished"] and not again["failed"]
    assert len(runs_of(uri, "sw")) == 2                     # no new cell run
    assert sum(line.startswith("sweep: skip ") for line in lines) == 2
    assert not any("SFT start" in line for line in lines)   # nothing to run: not even the SFT start is touched

    # The sweep's own store compares: both variants in the pick-banana row, the figures written.
    c = compare("sw", uri, tmp_path / "cmp", log=quiet)
    row = next(line for line in c["table"].splitlines() if line.startswith("| pick-banana"))
    assert row.count("/3; 95% CI") == 3, row                # SFT start, rapolicy, sequential: n/3 each
    assert all(p.stat().st_size > 0 for p in c["paths"])


def test_a_failing_cell_is_a_failed_run_with_its_error_and_the_sweep_goes_on(tmp_path, sft_ckpt, monkeypatch):
    # jobs/sweep.py, the `ray job submit` entrypoint; a broken SFT start (an empty directory) fails stack-blocks.
    spec = importlib.util.spec_from_file_location("sweep_job", ROOT / "jobs" / "sweep.py")
    job = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(job)
    monkeypatch.setenv("RAPOLICY_RUN_ROOT", str(tmp_path))
    (tmp_path / "empty").mkdir()
    argv = ["--tasks", "stack-blocks,pick-banana", "--variants", "sft", "--preset", "debug", "--experiment", "fail",
            "--sft-checkpoints", f"stack-blocks={tmp_path / 'empty'},pick-banana={sft_ckpt}", "--quiet"]
    assert job.main(argv) == 1                              # a failed cell: non-zero exit, after every cell ran
    uri = sqlite_uri(tmp_path / "sweep-fail")
    runs = runs_of(uri, "fail").set_index("tags.task")
    assert runs.loc["stack-blocks", "status"] == "FAILED"
    assert "policy checkpoint" in runs.loc["stack-blocks", "tags.error"], runs.loc["stack-blocks", "tags.error"]
    ok = runs.loc["pick-banana"]
    assert ok["status"] == "FINISHED" and ok["tags.variant"] == "sft" and ok["tags.mode"] == "none"
    # Variant sft: the final evaluation is the SFT start's; no online phase, so no rollout curves.
    assert ok["metrics.eval/success_rate"] == ok["metrics.eval/sft_success_rate"]
    assert ok["metrics.eval/trials"] == 3 and "metrics.rollout/success_rate" not in runs
    # A re-run retries the failed cell (a new FAILED run) and skips the finished one.
    assert job.main(argv) == 1
    again = runs_of(uri, "fail")
    assert sorted(again["status"]) == ["FAILED", "FAILED", "FINISHED"]


def test_concurrent_cells_run_as_ray_tasks(ray_local, tmp_path, sft_ckpt):
    cfg = sweep_args("--tasks", "pick-banana", "--variants", "sft", "--seeds", "0,1", "--preset", "debug",
                     "--experiment", "conc", "--run-root", str(tmp_path), "--concurrent", "2",
                     "--sft-checkpoints", f"pick-banana={sft_ckpt}")
    lines = []
    out = run_sweep(cfg, log=lines.append)
    assert sorted(out["finished"]) == ["pick-banana/sft/seed0", "pick-banana/sft/seed1"], out
    assert sum(line.startswith("sweep: started ") for line in lines) == 2
    runs = runs_of(sqlite_uri(tmp_path), "conc")
    assert sorted(runs["tags.seed"]) == ["0", "1"] and set(runs["status"]) == {"FINISHED"}


def test_train_variant_flag_runs_the_sft_variant(tmp_path, sft_ckpt, monkeypatch):
    # As in a fresh shell: mlflow.set_tracking_uri (earlier tests) exports MLFLOW_TRACKING_URI, which the job honours.
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    rc = main(["train", "--task", "pick-banana", "--preset", "debug", "--variant", "sft", "--sft-checkpoint",
               str(sft_ckpt), "--run-dir", str(tmp_path / "runs" / "sft"), "--experiment", "v", "--quiet"])
    assert rc == 0
    run = runs_of(sqlite_uri(tmp_path / "runs"), "v").iloc[0]
    assert run["status"] == "FINISHED" and run["tags.variant"] == "sft" and run["params.mode"] == "none"


def test_bad_sweep_arguments_fail_before_any_run(tmp_path):
    with pytest.raises(ValueError, match="Did you mean 'hg-dagger'"):
        sweep_args("--tasks", "pick-banana", "--variants", "rapolicy,hg-dager", "--run-root", str(tmp_path))
    with pytest.raises(ValueError, match="Did you mean 'pick-banana'"):
        sweep_args("--tasks", "pick-bananna", "--run-root", str(tmp_path))
    with pytest.raises(ValueError, match="--seeds wants comma-separated integers"):
        sweep_args("--tasks", "pick-banana", "--seeds", "0,x", "--run-root", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="SFT checkpoint of pick-banana"):
        sweep_args("--tasks", "pick-banana", "--sft-checkpoints", f"pick-banana={tmp_path / 'none'}")
    with pytest.raises(ValueError, match="offline_demo"):
        sweep_args("--tasks", "five-task", "--set", "offline_demo=true", "--run-root", str(tmp_path))
    assert not (tmp_path / "mlflow.db").exists()


def test_sweep_set_edits_the_base_of_every_cell_and_the_variant_still_applies(tmp_path):
    """The five-task setting's sweep: 30 demos, offline demos, 10 trials per prompt, for every variant."""
    from rapolicy_ray.experiment.sweep import Cell

    cfg = sweep_args("--tasks", "five-task", "--variants", "sft,rapolicy,hg-dagger", "--preset", "state",
                     "--set", "sft_demos=30", "--set", "offline_demos=true", "--set", "eval_trials=10",
                     "--run-root", str(tmp_path))
    cells = {v: cfg.cell_config(Cell("five-task", v, 0)) for v in ("sft", "rapolicy", "hg-dagger")}
    assert all((c.sft_demos, c.offline_demos, c.eval_trials) == (30, True, 10) for c in cells.values())
    assert [cells[v].mode for v in ("sft", "rapolicy", "hg-dagger")] == ["none", "concurrent", "concurrent"]
    assert cells["hg-dagger"].learner.actor_objective == "bc" != cells["rapolicy"].learner.actor_objective


# -- compare -------------------------------------------------------------------------------------------------

#: Final successes out of 20 per (task, variant) and seed 0, 1.
FINAL = {("plug-charger", "rapolicy"): (14, 18), ("plug-charger", "hg-dagger"): (10, 10),
         ("pick-banana", "rapolicy"): (19, 17), ("pick-banana", "hg-dagger"): (13, 7)}
#: Mean update-group seconds per variant (seed s adds 0.01 s).
GROUP_S = {"rapolicy": 0.30, "hg-dagger": 0.10}


def fake_run(client, exp_id, task, variant, seed, final, status="FINISHED", error=None):
    """A run as the job logs it: tags, SPEC §6 rollout metrics on both clocks, group times, final evaluation."""
    tags = {"task": task, "variant": variant, "seed": str(seed), "sweep_id": "s1", **({"error": error} if error else {})}
    rid = client.create_run(exp_id, run_name=f"{task}-{variant}-{seed}", tags=tags).info.run_id
    now = int(time.time() * 1000)
    ms = []
    rates = np.linspace(0.1, 0.9, 6) if variant == "rapolicy" else np.full(6, 0.4)
    for i, r in enumerate(rates):   # an interval every 10 s, 2 episodes each, robot seconds 30 per interval
        for k, v in (("rollout/success_rate", r), ("rollout/intervention_rate", 1 - r),
                     ("rollout/episodes", 2 * (i + 1))):
            ms += [Metric(k, float(v), now, 10 * (i + 1)), Metric(f"robot_time/{k}", float(v), now, 30 * (i + 1))]
    ms += [Metric("time/group_s", GROUP_S[variant] + 0.01 * seed + d, now, g) for g, d in enumerate((-0.05, 0.05), 1)]
    ms += [Metric("eval/successes", final, now, 1), Metric("eval/trials", 20, now, 1),
           Metric("eval/success_rate", final / 20, now, 1), Metric("eval/sft_successes", 1, now, 0),
           Metric("eval/sft_trials", 20, now, 0)]
    client.log_batch(rid, metrics=ms)
    client.set_terminated(rid, status)
    return rid


@pytest.fixture
def store(tmp_path):
    """A real sqlite MLflow store: 2 tasks x 2 variants x 2 seeds, a superseded run and a failed one."""
    uri = sqlite_uri(tmp_path)
    client = MlflowClient(uri)
    exp_id = client.create_experiment("cmp", artifact_location=(tmp_path / "artefacts").as_uri())
    # Superseded: an earlier FINISHED run of a cell that a later run repeats.
    fake_run(client, exp_id, "plug-charger", "rapolicy", 0, 0)
    time.sleep(0.01)
    for (task, variant), finals in FINAL.items():
        for seed, final in enumerate(finals):
            fake_run(client, exp_id, task, variant, seed, final)
    fake_run(client, exp_id, "pick-banana", "rapolicy", 2, 0, status="FAILED", error="RuntimeError: boom")
    return uri, client


def test_compare_builds_the_table_figures_and_a_comparison_run(store, tmp_path):
    uri, client = store
    out = compare("cmp", uri, tmp_path / "out", log=quiet)
    rows = {line.split(" | ")[0][2:]: line.strip("| ").split(" | ") for line in out["table"].splitlines()[2:]}
    assert out["table"].splitlines()[0] == "| task | SFT start | rapolicy | hg-dagger |"
    # plug-charger, rapolicy: 14/20 and 18/20 -> mean 80%, std (ddof=1) sqrt(2 * 0.1^2 / 1) = 14%.
    assert rows["plug-charger"] == ["plug-charger", "5% (1/20; 95% CI 1-24%)", "80 ± 14% (14/20, 18/20; 95% CI 65-90%)",
                                    "50 ± 0% (10/20, 10/20; 95% CI 35-65%)"]
    # pick-banana, hg-dagger: 65% and 35% -> mean 50%, std 0.3 / sqrt(2) = 21%.
    assert rows["pick-banana"][3] == "50 ± 21% (13/20, 7/20; 95% CI 35-65%)"
    assert rows["pick-banana"][2] == "90 ± 7% (19/20, 17/20; 95% CI 77-96%)"   # the FAILED seed-2 run is not averaged
    # Update-group time: per run the mean of its groups (0.30 + 0.01 seed), then over a task's seeds 0.305 ± 0.007.
    times = {line.split(" | ")[0][2:]: line.strip("| ").split(" | ") for line in out["group_times"].splitlines()[2:]}
    assert times["rapolicy"] == ["rapolicy", "0.305 ± 0.007", "0.305 ± 0.007", "0.305 ± 0.006"]
    assert times["hg-dagger"][1] == "0.105 ± 0.007"
    assert out["group_seconds"][("plug-charger", "rapolicy")] == pytest.approx(0.305)
    assert set(out["group_seconds"]) == {(t, v) for t in ("plug-charger", "pick-banana")
                                         for v in ("rapolicy", "hg-dagger")}
    names = sorted(p.name for p in out["paths"])
    assert names == sorted(["comparison.md", "group_time.png", "success_vs_online_minutes.png",
                            "success_vs_robot_minutes.png", "intervention_vs_online_minutes.png",
                            "intervention_vs_robot_minutes.png"])
    for p in out["paths"]:
        assert p.stat().st_size > 0
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (tmp_path / "out" / "comparison.md").read_text()
    assert "pick-banana/rapolicy/seed2 (FAILED" in md and "RuntimeError: boom" in md
    assert "plug-charger/rapolicy/seed0 (FINISHED" in md and "superseded" in md
    # The comparison run in the same experiment holds every file; it is not taken for a cell run.
    comp = runs_of(uri, "cmp").query("`tags.kind` == 'comparison'")
    assert len(comp) == 1 and comp.iloc[0]["status"] == "FINISHED" and comp.iloc[0]["run_id"] == out["run_id"]
    assert sorted(a.path for a in client.list_artifacts(out["run_id"])) == names
    assert compare("cmp", uri, tmp_path / "again", log=quiet)["runs"] == 8


def test_compare_curves_weight_intervals_by_episodes_and_average_seeds(store, tmp_path):
    _, client = store
    exp_id = client.get_experiment_by_name("cmp").experiment_id
    rid = client.create_run(exp_id, tags={"task": "stack-blocks", "variant": "rapolicy", "seed": "0"}).info.run_id
    now = int(time.time() * 1000)
    # Interval 1: 1 episode, success; interval 2: 3 episodes, none: over both, 1 success in 4 episodes.
    client.log_batch(rid, metrics=[Metric("rollout/success_rate", 1.0, now, 60), Metric("rollout/episodes", 1, now, 60),
                                   Metric("rollout/success_rate", 0.0, now, 120), Metric("rollout/episodes", 4, now, 120)])
    x, y = smoothed_rate(client, rid, "", "rollout/success_rate", window=2)
    assert np.allclose(x, [1.0, 2.0]) and np.allclose(y, [1.0, 0.25])
    grid, mean = mean_over_seeds([(np.array([0.0, 2.0]), np.array([0.0, 1.0])), (np.array([0.0, 1.0]), np.ones(2))],
                                 points=3)
    assert np.allclose(grid, [0, 1, 2]) and np.allclose(mean, [0.5, 0.75, 1.0])  # the short seed ends at 1 min
    assert success_cell([(3, 20)]) == "15% (3/20; 95% CI 5-36%)"
    assert success_cell([(10, 20), (20, 20)]) == "75 ± 35% (10/20, 20/20; 95% CI 60-86%)"  # the pooled 30/40


def test_compare_rejects_an_unknown_experiment(store, tmp_path):
    uri, _ = store
    with pytest.raises(ValueError, match="Did you mean 'cmp'"):
        compare("cmpp", uri, tmp_path / "out", log=quiet)


def test_compare_of_chosen_tasks_and_variants_keeps_their_order_and_names_a_missing_one(store, tmp_path):
    """The ablation figure's form: one task, the variants in the order asked for."""
    uri, _ = store
    out = compare("cmp", uri, tmp_path / "abl", tasks=("pick-banana",), variants=("hg-dagger", "rapolicy"), log=quiet)
    lines = out["table"].splitlines()
    assert lines[0] == "| task | SFT start | hg-dagger | rapolicy |" and len(lines) == 3
    assert lines[2].startswith("| pick-banana | ") and out["runs"] == 4
    md = (tmp_path / "abl" / "comparison.md").read_text()
    assert "pick-banana/rapolicy/seed2 (FAILED" in md and "plug-charger" not in md
    with pytest.raises(ValueError, match="Did you mean 'hg-dagger'"):
        compare("cmp", uri, tmp_path / "bad", variants=("rapolicy", "hg-dager"), log=quiet)


def test_a_variant_listed_twice_in_the_order_comes_once():
    """results.py orders by its table's variants then every variant (notebook §5's tables had each row twice)."""
    assert ordered(["rapolicy", "sft", "zeta"], ["sft", "rapolicy", "sft", "hg-dagger", "rapolicy"]) == \
        ["sft", "rapolicy", "zeta"]
