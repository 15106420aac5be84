"""LeRobotDataset v3.0 export and import (issue 18): exact round trips, the format's structure, SFT from an
imported dataset, and bad datasets refused with nothing written. Real MuJoCo demos, real parquet on disk."""

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from rapolicy_ray.data.demos import DemoWriter, EpisodeBuffer, column_numpy, read_demos, read_meta
from rapolicy_ray.data.lerobot import DATA_PATH, check_dataset, png
from rapolicy_ray.data.lerobot_export import export_lerobot
from rapolicy_ray.data.lerobot_import import import_lerobot
from rapolicy_ray.data.record import record_demos
from rapolicy_ray.envs import TASKS


def with_operator_episodes(out: Path, task: str, image_size: int | None, rng) -> None:
    """Two episodes as rollout records them: operator steps, a failure, a time-limit ending."""
    t = TASKS[task]()
    writer = DemoWriter(out, task, t.state_dim, image_size,
                        meta={"control_hz": 10.0, "chunk_len": t.chunk_len, "prompts": list(t.prompts)})
    for k, (n, success, truncated) in enumerate(((7, False, True), (5, True, False))):
        ep = EpisodeBuffer(seed=100 + k, prompt=k % len(t.prompts), instruction=t.prompts[k % len(t.prompts)])
        for i in range(n):
            obs = {"proprio": rng.standard_normal(11).astype(np.float32)}
            if image_size:
                obs.update(wrist_rgb=rng.integers(0, 256, (image_size, image_size, 3), np.uint8),
                           scene_rgb=rng.integers(0, 256, (image_size, image_size, 3), np.uint8))
            end = i == n - 1
            ep.add(obs, {"privileged": rng.standard_normal(t.state_dim).astype(np.float32)},
                   rng.uniform(-1, 1, 5).astype(np.float32), 10.0 * (end and success), end and not truncated,
                   end and truncated, intervened=bool(i % 3 == 1))
        writer.write(ep, success)


def same_demos(a: Path, b: Path) -> None:
    ta, tb = read_demos(a), read_demos(b)
    assert ta.column_names == tb.column_names and ta.num_rows == tb.num_rows
    for c in ta.column_names:
        assert np.array_equal(column_numpy(ta, c), column_numpy(tb, c)), c
    ma, mb = read_meta(a), read_meta(b)
    assert {k: v for k, v in mb.items() if k != "imported_from"} == ma


@pytest.mark.parametrize("task,image_size", [("plug-charger", 32), ("five-task", None)])
def test_export_then_import_round_trips_frames_actions_masks_boundaries_and_prompts(tmp_path, task, image_size):
    demos = tmp_path / "demos"
    if task == "plug-charger":
        record_demos(task, 2, seed=0, out=demos, image_size=image_size, progress=False)
    else:
        with_operator_episodes(demos, task, image_size, np.random.default_rng(0))
    s = export_lerobot(demos, tmp_path / "lerobot")
    info = check_dataset(tmp_path / "lerobot")
    assert info["total_episodes"] == s["episodes"] == len(set(column_numpy(read_demos(demos), "episode_id")))
    assert ("observation.images.wrist" in info["features"]) == (image_size is not None)
    import_lerobot(tmp_path / "lerobot", tmp_path / "back", task)
    same_demos(demos, tmp_path / "back")
    if task == "five-task":  # the operator's mask and the endings are what online learning keeps
        t = read_demos(tmp_path / "back")
        assert column_numpy(t, "intervened").any() and column_numpy(t, "truncated").any()
        assert sorted(set(t.column("instruction").to_pylist())) == sorted(TASKS[task]().prompts[:2])


def test_the_exported_tree_is_lerobots_v3_layout_and_the_check_catches_a_broken_one(tmp_path):
    with_operator_episodes(tmp_path / "demos", "plug-charger", 16, np.random.default_rng(1))
    root = tmp_path / "lerobot"
    export_lerobot(tmp_path / "demos", root)
    for rel in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet",
                "data/chunk-000/file-000.parquet"):
        assert (root / rel).is_file(), rel
    info = json.loads((root / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == 12 and info["fps"] == 10.0
    assert info["features"]["observation.images.wrist"]["dtype"] == "image"
    data = pq.read_table(root / "data/chunk-000/file-000.parquet")
    assert np.allclose(data.column("timestamp").to_numpy(), data.column("frame_index").to_numpy() / 10.0)
    assert data.column("observation.images.wrist")[0].as_py()["bytes"][:4] == b"\x89PNG"
    stats = json.loads((root / "meta/stats.json").read_text())
    red = column_numpy(read_demos(tmp_path / "demos"), "wrist_rgb")[..., 0].mean() / 255  # per channel, in [0, 1]
    assert set(stats) == set(info["features"]) and stats["observation.images.wrist"]["mean"][0] == [[pytest.approx(red)]]
    tasks = pq.read_table(root / "meta/tasks.parquet")
    assert tasks.column("task").to_pylist() == ["plug the charger into the socket"]
    # A tree whose timestamps or totals lie fails the check, naming the problem.
    info["total_frames"] = 13
    (root / "meta/info.json").write_text(json.dumps(info))
    with pytest.raises(ValueError, match="12 frames in data/, total_frames says 13"):
        check_dataset(root)


def test_sft_runs_from_an_imported_dataset(tmp_path):
    from rapolicy_ray.policy.config import preset
    from rapolicy_ray.workflows.workflow import run_sft

    record_demos("plug-charger", 2, seed=0, out=tmp_path / "demos", image_size=None, progress=False)
    export_lerobot(tmp_path / "demos", tmp_path / "lerobot")
    import_lerobot(tmp_path / "lerobot", tmp_path / "imported", "plug-charger")
    ckpt, result = run_sft("plug-charger", preset("debug-state"), tmp_path / "sft", demo_dir=tmp_path / "imported",
                           trials=1, progress=False, log=lambda *a: None)
    summary = json.loads((tmp_path / "sft" / "sft.json").read_text())
    assert Path(summary["demos_dir"]) == tmp_path / "imported" and summary["mse_after"] < summary["mse_before"]
    assert (Path(ckpt) / "actor.safetensors").exists() and result.trials == 1


def rewrite_data(root: Path, edit) -> None:
    path = root / DATA_PATH.format(chunk_index=0, file_index=0)
    pq.write_table(edit(pq.read_table(path)), path)


def image_of_size(table: pa.Table, side: int) -> pa.Table:
    cells = table.column("observation.images.wrist").to_pylist()
    cells[3] = {"bytes": png(np.zeros((side, side, 3), np.uint8)), "path": None}
    i = table.column_names.index("observation.images.wrist")
    return table.set_column(i, "observation.images.wrist", pa.array(cells, table.schema.field(i).type))


def other_action_size(root: Path) -> None:
    info = json.loads((root / "meta/info.json").read_text())
    info["features"]["action"]["shape"] = [7]
    (root / "meta/info.json").write_text(json.dumps(info))


BAD = {
    "another action size": (other_action_size, "'action' has shape \\[7\\], task 'plug-charger' takes \\[5\\]"),
    "a missing meta file": (lambda r: (r / "meta/stats.json").unlink(), "meta/stats.json is missing"),
    "a truncated parquet": (lambda r: (r / DATA_PATH.format(chunk_index=0, file_index=0)).write_bytes(
        (r / DATA_PATH.format(chunk_index=0, file_index=0)).read_bytes()[:200]), "not a readable parquet file"),
    "an image of the wrong size": (lambda r: rewrite_data(r, lambda t: image_of_size(t, 8)),
                                   "frame 3 is 8x8, the dataset declares 16x16"),
}


@pytest.mark.parametrize("what", sorted(BAD))
def test_a_bad_dataset_is_refused_with_the_problem_and_nothing_is_written(tmp_path, what):
    with_operator_episodes(tmp_path / "demos", "plug-charger", 16, np.random.default_rng(2))
    root = tmp_path / "lerobot"
    export_lerobot(tmp_path / "demos", root)
    spoil, message = BAD[what]
    spoil(root)
    out = tmp_path / "out" / "imported"
    with pytest.raises((ValueError, FileNotFoundError), match=message):
        import_lerobot(root, out, "plug-charger")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_rollout_records_whole_episodes_that_export_like_demos(tmp_path):
    """What online learning collected (the executed actions, the operator's steps, success) as a demo directory,
    then a LeRobot dataset: the rollout's episode and the recorded one agree step for step."""
    from rapolicy_ray.config.builder import Builder
    from rapolicy_ray.config.train_config import TrainConfig
    from rapolicy_ray.envs import make_env
    from rapolicy_ray.experts.operator import SimulatedOperator
    from rapolicy_ray.policy.config import preset
    from rapolicy_ray.policy.policy import Policy
    from rapolicy_ray.rollout.worker import RolloutConfig, RolloutWorker

    env = make_env("plug-charger", render=True, image_size=32, max_steps=60)
    policy = Policy.build("plug-charger", 5, preset("debug").policy)  # a (tiny, untrained) vision policy: frames
    recorder = Builder(TrainConfig(record_episodes=True)).recorder(env, tmp_path / "run")
    worker = RolloutWorker(env, policy, SimulatedOperator(env, seed=0), RolloutConfig(sigma=0.3), seed=0,
                           recorder=recorder)
    episodes = [worker.run_episode(seed)[0] for seed in (0, 1)]
    out = tmp_path / "run" / "episodes" / "robot-0"
    table = read_demos(out)
    for k, ep in enumerate(episodes):
        rows = column_numpy(table, "episode_id") == k
        steps = int(ep.length)
        executed = np.concatenate([a[: min(len(a), steps - int(s))] for a, s in zip(ep.actions, ep.step)])
        mask = np.concatenate([m[: min(len(m), steps - int(s))] for m, s in zip(ep.intervened, ep.step)])
        assert rows.sum() == steps and np.array_equal(column_numpy(table, "action")[rows], executed)
        assert np.array_equal(column_numpy(table, "intervened")[rows], mask) and mask.any()
        assert column_numpy(table, "success")[rows].all() == ep.success
        assert column_numpy(table, "wrist_rgb")[rows].shape == (steps, 32, 32, 3)
    export_lerobot(out, tmp_path / "lerobot")
    import_lerobot(tmp_path / "lerobot", tmp_path / "back", "plug-charger")
    same_demos(out, tmp_path / "back")


def test_a_real_robots_dataset_without_privileged_state_imports_with_its_cameras(tmp_path):
    with_operator_episodes(tmp_path / "demos", "plug-charger", 16, np.random.default_rng(3))
    root = tmp_path / "lerobot"
    export_lerobot(tmp_path / "demos", root)
    info = json.loads((root / "meta/info.json").read_text())
    del info["features"]["observation.environment_state"]  # what a lab's dataset has: cameras, proprio, actions
    stats = json.loads((root / "meta/stats.json").read_text())
    del stats["observation.environment_state"]
    (root / "meta/info.json").write_text(json.dumps(info))
    (root / "meta/stats.json").write_text(json.dumps(stats))
    rewrite_data(root, lambda t: t.drop_columns(["observation.environment_state"]))
    import_lerobot(root, tmp_path / "back", "plug-charger")
    back, orig = read_demos(tmp_path / "back"), read_demos(tmp_path / "demos")
    assert not column_numpy(back, "state").any() and "absent" in read_meta(tmp_path / "back")["privileged_state"]
    for c in ("wrist_rgb", "action", "intervened", "proprio"):
        assert np.array_equal(column_numpy(back, c), column_numpy(orig, c)), c
