"""Bad input, as the user meets it: each case through ``rapolicy``'s own entry point.

Every case must give exit status 2 and one line on stderr that names the
problem (and, where there is one, the fix), with no traceback, before anything
is started or written. ``python -m tests.test_bad_input`` rewrites
docs/BAD_INPUT.md from these same cases with the messages they produce now.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from rapolicy_ray.cli import main
from rapolicy_ray.policy.config import preset
from rapolicy_ray.policy.policy import Policy
from rapolicy_ray.workflows.pretrain import SHIPPED_ENCODER

TRAIN = ["train", "--task", "plug-charger", "--preset", "debug", "--run-dir", "{tmp}/run"]
TRAIN_S3 = ["train", "--task", "plug-charger", "--preset", "debug", "--run-dir", "s3://rapolicy-runs/run"]
FINETUNE = ["finetune-encoder", "--task", "plug-charger", "--out", "{tmp}/ft"]

#: (what was tried, argv with {tmp} and {plug} placeholders, fragments the message must hold)
CASES = [
    ("unknown task", ["train", "--task", "plug-charge", "--preset", "debug"], ["unknown task", "'plug-charger'"]),
    ("unknown train preset", ["train", "--task", "plug-charger", "--preset", "debgu"], ["Did you mean 'debug'"]),
    ("online budget of 0 minutes", TRAIN + ["--budget-minutes", "0"], ["--budget-minutes: must be a finite number > 0"]),
    ("negative online budget", TRAIN + ["--budget-minutes", "-3"], ["--budget-minutes: must be a finite number > 0"]),
    ("budget of 0 update groups", TRAIN + ["--groups", "0"], ["--groups: must be an integer >= 1"]),
    ("the replay placed on another node with a local run root", TRAIN + ["--replay-resources", "replay=1"],
     ["--replay-resources places the replay on another node", "s3://bucket/run", "this machine's disk"]),
    ("weights sent in a type the wire does not carry", TRAIN + ["--set", "publish_dtype=float16"],
     ["unknown publish_dtype 'float16'", "Valid: float32, bfloat16"]),
    ("a robot given up on at once", TRAIN + ["--set", "robot_lost_after_s=0"], ["robot_lost_after_s=0.0 must be > 0"]),
    ("no learner workers", TRAIN + ["--learner-workers", "0"], ["--learner-workers: must be an integer >= 1"]),
    ("batch not divisible by the workers",
     ["train", "--task", "plug-charger", "--learner-workers", "3"], ["not divisible by 3 learner workers"]),
    ("misspelled config key", TRAIN + ["--set", "learner.lrr=1e-4"], ["unknown config key", "Did you mean 'lr'"]),
    ("misspelled config section", TRAIN + ["--set", "lerner.lr=1e-4"], ["Did you mean 'learner'"]),
    ("a number that is not one", TRAIN + ["--set", "learner.lr=fast"], ["learner.lr='fast'", "finite float"]),
    ("a robot factory that is not MODULE:NAME", TRAIN + ["--env", "my_robot"], ["not a MODULE:NAME reference"]),
    ("a robot module that is not installed", TRAIN + ["--env", "my_lab.robot:make_robot"],
     ["module 'my_lab.robot' cannot be imported", "PYTHONPATH"]),
    ("a policy class the module does not have", TRAIN + ["--policy-class", "rapolicy_ray.policy.policy:Polcy"],
     ["has no 'Polcy'", "Policy"]),
    ("a NaN hyper-parameter", TRAIN + ["--set", "learner.losses.beta=nan"], ["finite float"]),
    ("negative learning rate", TRAIN + ["--set", "learner.lr=-1"], ["must be > 0, got -1.0"]),
    ("the likelihood's sigma set apart from the rollout's", TRAIN + ["--set", "learner.losses.sigma=0.05"],
     ["learner.losses.sigma is rollout.sigma now", "--set rollout.sigma=0.05"]),
    ("no exploration noise for the stored-latent likelihood", TRAIN + ["--set", "rollout.sigma=0"],
     ["rollout.sigma must be > 0, got 0.0"]),
    ("expectile outside (0, 1)", TRAIN + ["--set", "learner.losses.expectile=1.5"], ["expectile=1.5"]),
    ("a value for a whole section", TRAIN + ["--set", "learner=3"], ["is a section", "lr"]),
    ("an override without a value", TRAIN + ["--set", "learner.lr"], ["expected KEY=VALUE"]),
    ("a field treated as a section", TRAIN + ["--set", "learner.lr.max=1"], ["is a value, not a section"]),
    ("operator patience 0", TRAIN + ["--set", "operator.patience=0"], ["patience", ">= 1"]),
    ("negative exploration noise", TRAIN + ["--set", "rollout.sigma=-0.1"], ["sigma", ">= 0"]),
    ("pace of 0 robot seconds per group", TRAIN + ["--set", "robot_seconds_per_group=0"],
     ["robot_seconds_per_group=0.0 must be > 0"]),
    ("a take-over limit below 0", TRAIN + ["--set", "operator.max_takeovers=-1"], ["max_takeovers must be >= 0"]),
    ("a boolean that is not one", TRAIN + ["--set", "operator.enabled=maybe"], ["expected a bool"]),
    ("replay capacity 0", TRAIN + ["--set", "replay_capacity=0"], ["replay_capacity=0 must be > 0"]),
    ("zero evaluation trials", TRAIN + ["--set", "eval_trials=0"], ["eval_trials=0 must be > 0"]),
    ("unknown actor objective", TRAIN + ["--set", "learner.actor_objective=bcc"], ["Did you mean 'bc'"]),
    ("contradictory variant fields",
     TRAIN + ["--set", "learner.actor_objective=bc", "--set", "learner.q_target=predicted-action"],
     ["has no effect with actor_objective 'bc'"]),
    ("0 Euler steps", TRAIN + ["--set", "rollout.flow_steps=0"], ["rollout: flow_steps=0 (must be None or >= 1)"]),
    ("SFT checkpoint that does not exist", TRAIN + ["--sft-checkpoint", "{tmp}/nowhere"], ["nowhere", "missing"]),
    ("SFT checkpoint of another task",
     ["train", "--task", "pick-banana", "--preset", "debug", "--sft-checkpoint", "{plug}", "--run-dir", "{tmp}/run"],
     ["is for task 'plug-charger', not 'pick-banana'"]),
    ("a directory that is not a checkpoint", TRAIN + ["--sft-checkpoint", "{tmp}/foreign"],
     ["foreign is not a policy checkpoint"]),
    ("hil-serl from another method's SFT start",
     ["train", "--task", "plug-charger", "--preset", "debug", "--variant", "hil-serl", "--sft-checkpoint", "{plug}",
      "--run-dir", "{tmp}/hil-run"], ["holds a flow actor", "drop --sft-checkpoint"]),
    ("the SAC objective on a flow policy", TRAIN + ["--sft-checkpoint", "{plug}", "--set", "learner.actor_objective=sac"],
     ["trains a gaussian actor", "--variant hil-serl"]),
    ("a critic of one head", TRAIN + ["--set", "learner.critic.ensemble=1"], ["ensemble must be >= 2"]),
    ("a LeRobot dataset without meta/stats.json",
     ["demos", "import", "--dataset", "{tmp}/lr-nostats", "--task", "plug-charger", "--out", "{tmp}/imported"],
     ["meta/stats.json is missing"]),
    ("a LeRobot dataset of another action size",
     ["demos", "import", "--dataset", "{tmp}/lr-7d", "--task", "plug-charger", "--out", "{tmp}/imported"],
     ["has shape [7], task 'plug-charger' takes [5]"]),
    ("a LeRobot export over existing files", ["demos", "export", "--format", "lerobot", "--demos", "{tmp}/lr-demos",
                                              "--out", "{tmp}/lr-7d"], ["already exists and is not empty"]),
    ("an openpi address with no server", ["eval", "--openpi", "127.0.0.1:9", "--task", "plug-charger"],
     ["no openpi policy server at ws://127.0.0.1:9"]),
    ("eval of a checkpoint and a served policy at once",
     ["eval", "--openpi", "127.0.0.1:9", "--checkpoint", "{plug}", "--task", "plug-charger"],
     ["either --checkpoint DIR", "or --openpi HOST:PORT"]),
    ("eval with 0 trials", ["eval", "--checkpoint", "{plug}", "--task", "plug-charger", "--trials", "0"],
     ["--trials: must be an integer >= 1"]),
    ("eval of a checkpoint on another task", ["eval", "--checkpoint", "{plug}", "--task", "stack-blocks"],
     ["is for task 'plug-charger', not 'stack-blocks'"]),
    ("demos into a directory that holds demos", ["demos", "--task", "plug-charger", "--n", "1", "--no-images",
                                                 "--quiet", "--out", "{tmp}/used"], ["already", "used"]),
    ("unknown encoder preset", ["pretrain-encoder", "--preset", "defualt", "--out", "{tmp}/enc"],
     ["Did you mean 'default'"]),
    ("a corrupt encoder file", ["sft", "--task", "plug-charger", "--run-dir", "{tmp}/sft-run", "--encoder",
                                "{tmp}/corrupt-encoder"], ["checksum", "rapolicy pretrain-encoder --preset default"]),
    ("a run directory that already holds a run", ["train", "--task", "plug-charger", "--preset", "debug",
                                                  "--run-dir", "{tmp}/used-run"], ["already holds", "--resume"]),
    ("resume of a directory that is not a run", ["train", "--resume", "{tmp}/foreign"], ["cannot resume", "run.json"]),
    ("resume of a run from an incompatible version", ["train", "--resume", "{tmp}/old-run"],
     ["version 0", "start a new run directory"]),
    # Issue 40: inputs that were accepted, crashed later, or gave an unclear message.
    ("a NaN robot budget", TRAIN + ["--robot-minutes", "nan"], ["--robot-minutes: expected a finite number, got 'nan'"]),
    ("an infinite robot budget", TRAIN + ["--robot-minutes", "inf"], ["--robot-minutes: expected a finite number"]),
    ("a NaN budget through --set", TRAIN + ["--set", "budget.robot_minutes=nan"], ["finite float"]),
    ("eval with 0 Euler steps", ["eval", "--checkpoint", "{plug}", "--task", "plug-charger", "--flow-steps", "0"],
     ["--flow-steps: must be an integer >= 1, got 0"]),
    ("eval with -2 Euler steps", ["eval", "--checkpoint", "{plug}", "--task", "plug-charger", "--flow-steps", "-2"],
     ["--flow-steps: must be an integer >= 1, got -2"]),
    ("SFT on 0 demos", ["sft", "--task", "plug-charger", "--preset", "debug-state", "--demos", "0",
                        "--run-dir", "{tmp}/sft-run"], ["--demos: must be an integer >= 1, got 0"]),
    ("SFT on -2 demos", ["sft", "--task", "plug-charger", "--preset", "debug-state", "--demos", "-2",
                         "--run-dir", "{tmp}/sft-run"], ["--demos: must be an integer >= 1, got -2"]),
    ("SFT from an empty demo directory", ["sft", "--task", "plug-charger", "--preset", "debug-state", "--demo-dir",
                                          "{tmp}/empty", "--run-dir", "{tmp}/sft-run"],
     ["--demo-dir", "empty holds no recorded demos", "rapolicy demos --task plug-charger --out DIR"]),
    ("SFT from a demo directory without meta.json", ["sft", "--task", "plug-charger", "--preset", "debug-state",
                                                     "--demo-dir", "{tmp}/no-meta", "--run-dir", "{tmp}/sft-run"],
     ["holds 1 episode files but no meta.json"]),
    ("SFT whose run holds an interrupted recording", ["sft", "--task", "plug-charger", "--preset", "debug-state",
                                                      "--run-dir", "{tmp}/half-sft"],
     ["half-sft/demos holds 1 episode files but no meta.json", "another --run-dir"]),
    ("a demo file of another schema", ["sft", "--task", "plug-charger", "--preset", "debug-state", "--demo-dir",
                                       "{tmp}/mixed-demos", "--run-dir", "{tmp}/sft-run"],
     ["mixed-demos/episode_000001.arrow has another schema than episode_000000.arrow"]),
    ("a negative run seed", TRAIN + ["--seed", "-1"], ["--seed: must be an integer in [0, "]),
    ("a negative run seed through --set", TRAIN + ["--set", "seed=-1"], ["seed must be an integer in [0, "]),
    ("a negative evaluation seed", ["eval", "--checkpoint", "{plug}", "--task", "plug-charger", "--seed", "-1"],
     ["--seed: must be an integer in [0, "]),
    ("a robot module that raises on import", TRAIN + ["--env", "tests.user_parts_broken:make_robot"],
     ["module 'tests.user_parts_broken' raised RuntimeError: robot driver not found"]),
    ("a policy module that raises on import", TRAIN + ["--policy-class", "tests.user_parts_broken:Policy"],
     ["module 'tests.user_parts_broken' raised RuntimeError"]),
    ("a robot factory that returns a str", TRAIN + ["--env", "tests.user_parts:make_str"],
     ["factories.env 'tests.user_parts:make_str' returned a str, not a RobotEnv"]),
    ("a policy class whose load returns a str", TRAIN + ["--sft-checkpoint", "{plug}", "--policy-class",
                                                         "tests.user_parts:StrLoader"],
     ["factories.policy 'tests.user_parts:StrLoader' returned a str, not a VLAPolicy"]),
    ("a run directory that is a file", ["train", "--task", "plug-charger", "--preset", "debug", "--run-dir",
                                        "{tmp}/a-file"], ["--run-dir", "a-file is a file, not a directory"]),
    ("a run directory under a file", ["train", "--task", "plug-charger", "--preset", "debug", "--run-dir",
                                      "{tmp}/a-file/run"], ["cannot be made", "a-file is a file"]),
    ("a run directory that cannot be made", ["train", "--task", "plug-charger", "--preset", "debug", "--run-dir",
                                             "/sys/rapolicy-run"], ["/sys/rapolicy-run cannot be made", "refuses"]),
    ("demos into a file", ["demos", "--task", "plug-charger", "--n", "1", "--no-images", "--out", "{tmp}/a-file"],
     ["--out", "a-file is a file, not a directory"]),
    ("a checkpoint whose config.json is not JSON", ["eval", "--checkpoint", "{tmp}/bad-config", "--task",
                                                    "plug-charger"], ["bad-config/config.json is not valid JSON"]),
    ("a LeRobot dataset whose meta/info.json is not JSON",
     ["demos", "import", "--dataset", "{tmp}/lr-badinfo", "--task", "plug-charger", "--out", "{tmp}/imported"],
     ["lr-badinfo/meta/info.json is not valid JSON"]),
    ("resume of a run whose run.json is not JSON", ["train", "--resume", "{tmp}/bad-record"],
     ["bad-record/run.json is not valid JSON"]),
    ("an unknown policy preset through --set", TRAIN + ["--set", "policy_preset=bogus"], ["unknown policy preset 'bogus'"]),
    ("a misspelled vision preset", ["train", "--task", "plug-charger", "--preset", "visio"],
     ["Did you mean 'vision'", "vision"]),
    ("an integer flag given a float", TRAIN + ["--groups", "1e12"], ["--groups: expected an integer, got '1e12'"]),
    ("an image side past any camera", ["demos", "--task", "plug-charger", "--image-size", "100000", "--out",
                                       "{tmp}/big"], ["--image-size: must be an image side of 16 to 2048 px"]),
    # finetune-encoder: refused before minutes of frames are gathered.
    ("an encoder fine-tune of 0 steps", FINETUNE + ["--steps", "0"], ["--steps: must be an integer >= 1, got 0"]),
    ("a fine-tuned encoder into a file", ["finetune-encoder", "--task", "plug-charger", "--out", "{tmp}/a-file"],
     ["--out", "a-file is a file, not a directory"]),
    ("a fine-tune on a policy that does not exist", FINETUNE + ["--policy-dir", "{tmp}/nowhere"],
     ["--policy-dir", "nowhere is not a policy checkpoint", "rapolicy sft --preset default"]),
    ("a fine-tune on a policy of another task",
     ["finetune-encoder", "--task", "pick-banana", "--out", "{tmp}/ft", "--policy-dir", "{plug}"],
     ["is for task 'plug-charger', not 'pick-banana'"]),
    ("a fine-tune on a state policy's decisions", FINETUNE + ["--policy-dir", "{plug}"],
     ["is a state policy", "pass a vision policy checkpoint"]),
]

#: Cases the local Ray of the tests (4 CPUs) must refuse: (what, argv, fragments).
RAY_CASES = [
    ("more learner workers than the cluster's CPUs", TRAIN + ["--learner-workers", "8"],
     ["cannot place this run", "8 CPU (has 4)", "--learner-workers"]),
    ("more robots than the cluster's CPUs", TRAIN + ["--rollout-actors", "1000000000000"],
     ["cannot place this run", "1e+12 CPU (has 4)"]),
]

#: Cases that need an environment: (what, argv, fragments, environment variables).
ENV_CASES = [
    ("a job sent to an address with no cluster", TRAIN, ["no Ray cluster at RAY_ADDRESS='127.0.0.1:9'",
                                                         "ray start --head"], {"RAY_ADDRESS": "127.0.0.1:9"}),
    ("a dashboard URL as the Ray address", TRAIN, ["dashboard (job API) address"],
     {"RAY_ADDRESS": "http://127.0.0.1:8265"}),
    # A run root on an object store (docs/CLUSTER.md); a missing bucket needs a server: tests/test_storage.py.
    ("a run root on an S3 endpoint that does not answer", TRAIN_S3, ["the store does not answer", "AWS_ENDPOINT_URL"],
     {"AWS_ENDPOINT_URL": "http://127.0.0.1:9", "AWS_ACCESS_KEY_ID": "key", "AWS_SECRET_ACCESS_KEY": "secret"}),
    ("a run root on S3 without credentials", TRAIN_S3, ["no AWS credentials found", "instance role"],
     {"AWS_ACCESS_KEY_ID": "", "AWS_SECRET_ACCESS_KEY": "", "AWS_SESSION_TOKEN": "", "AWS_EC2_METADATA_DISABLED": "true",
      "AWS_SHARED_CREDENTIALS_FILE": "/nonexistent/credentials", "AWS_CONFIG_FILE": "/nonexistent/config"}),
]


def make_fixtures(tmp: Path) -> dict[str, str]:
    """What the cases point at: a real plug-charger checkpoint, a foreign directory, a used demo dir."""
    plug = Policy.build("plug-charger", 5, preset("debug-state").policy, state_dim=10).save(tmp / "plug")
    (tmp / "foreign").mkdir()
    (tmp / "foreign" / "policy.json").write_text('{"format": "something-else"}')
    used = tmp / "used"
    used.mkdir()
    schema = pa.schema([("x", pa.float32())])
    with pa.OSFile(str(used / "episode_000000.arrow"), "wb") as f, pa.ipc.new_file(f, schema) as w:
        w.write_table(pa.table({"x": np.zeros(3, np.float32)}))  # a recording already there
    (used / "meta.json").write_text("{}")
    (tmp / "used-run" / "replay").mkdir(parents=True)
    shutil.copy(used / "episode_000000.arrow", tmp / "used-run" / "replay" / "shard_000000.arrow")
    (tmp / "old-run").mkdir()
    (tmp / "old-run" / "run.json").write_text('{"format": "rapolicy-run", "format_version": 0}')
    (tmp / "old-run" / "train_config.json").write_text("{}")
    shutil.copytree(SHIPPED_ENCODER, tmp / "corrupt-encoder")
    weights = tmp / "corrupt-encoder" / "encoder.safetensors"
    data = bytearray(weights.read_bytes())
    data[-100] ^= 0xFF  # one flipped byte in the weights
    weights.write_bytes(bytes(data))
    _lerobot_fixtures(tmp)
    _issue_40_fixtures(tmp, used / "episode_000000.arrow")
    return {"tmp": str(tmp), "plug": str(plug)}


def _issue_40_fixtures(tmp: Path, foreign_episode: Path) -> None:
    """An empty directory, a file, demo directories missing meta.json or mixing schemas, damaged JSON files."""
    from rapolicy_ray.data.record import record_demos

    (tmp / "empty").mkdir()
    (tmp / "a-file").write_text("not a directory")
    for d in (tmp / "no-meta", tmp / "half-sft" / "demos"):
        d.mkdir(parents=True)
        shutil.copy(foreign_episode, d / "episode_000000.arrow")
    record_demos("plug-charger", 1, 0, tmp / "mixed-demos", image_size=None, progress=False)
    shutil.copy(foreign_episode, tmp / "mixed-demos" / "episode_000001.arrow")
    shutil.copytree(tmp / "plug", tmp / "bad-config")
    (tmp / "bad-config" / "config.json").write_text('{"format": "rapolicy-policy", ')
    shutil.copytree(tmp / "lr-7d", tmp / "lr-badinfo")
    (tmp / "lr-badinfo" / "meta" / "info.json").write_text("{codebase_version: v3.0}")
    (tmp / "bad-record").mkdir()
    (tmp / "bad-record" / "run.json").write_text('{"format": "rapolicy-run", "format_version": 1')
    (tmp / "bad-record" / "train_config.json").write_text("{}")


def _lerobot_fixtures(tmp: Path) -> None:
    """Two exported LeRobot datasets, one without meta/stats.json, one whose actions are 7-d."""
    from rapolicy_ray.data.lerobot_export import export_lerobot

    from .test_lerobot import other_action_size, with_operator_episodes

    with_operator_episodes(tmp / "lr-demos", "plug-charger", None, np.random.default_rng(0))
    for name in ("lr-nostats", "lr-7d"):
        export_lerobot(tmp / "lr-demos", tmp / name)
    (tmp / "lr-nostats" / "meta" / "stats.json").unlink()
    other_action_size(tmp / "lr-7d")


def run_case(argv: list[str], where: dict[str, str]) -> tuple[int, str]:
    """(exit status, stderr) of ``rapolicy ARGV`` run in this process."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        rc = main([a.format(**where) for a in argv])
    return rc, err.getvalue().strip()


@pytest.fixture(scope="module")
def where(tmp_path_factory):
    return make_fixtures(tmp_path_factory.mktemp("bad_input"))


@pytest.mark.parametrize("what,argv,fragments", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_clear_line(what, argv, fragments, where):
    before = sorted(p.name for p in Path(where["tmp"]).rglob("*"))
    rc, err = run_case(argv, where)
    assert rc == 2, f"{what}: exit status {rc}, stderr {err!r}"
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    for fragment in fragments:
        assert fragment in err, f"{what}: {fragment!r} not in {err!r}"
    # Nothing written, nothing already recorded touched.
    assert sorted(p.name for p in Path(where["tmp"]).rglob("*")) == before


@pytest.mark.parametrize("what,argv,fragments,env", ENV_CASES, ids=[c[0] for c in ENV_CASES])
def test_bad_environment_is_one_clear_line(what, argv, fragments, env, where, monkeypatch):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    test_bad_input_is_one_clear_line(what, argv, fragments, where)


@pytest.mark.parametrize("what,argv,fragments", RAY_CASES, ids=[c[0] for c in RAY_CASES])
def test_a_run_the_cluster_cannot_place_is_one_clear_line(what, argv, fragments, where, ray_local):
    test_bad_input_is_one_clear_line(what, argv, fragments, where)


def test_the_help_lists_every_train_preset_and_variant():
    from rapolicy_ray.experiment.train_args import PRESET_NAMES, VARIANT_NAMES
    from rapolicy_ray.config.train_config import TRAIN_PRESETS
    from rapolicy_ray.config.variants import VARIANTS

    assert sorted(PRESET_NAMES.split(", ")) == sorted(TRAIN_PRESETS)
    assert sorted(VARIANT_NAMES.split(", ")) == sorted(VARIANTS)


def test_there_are_at_least_25_cases():
    names = [c[0] for c in CASES + ENV_CASES + RAY_CASES]
    assert len(names) >= 25 and len(set(names)) == len(names)


def write_table(out: Path) -> None:
    """docs/BAD_INPUT.md from the cases, with the messages they produce now."""
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as d:
        where = make_fixtures(Path(d))
        for what, argv, _, env in [(*c, {}) for c in CASES + RAY_CASES] + ENV_CASES:
            saved = {k: os.environ.get(k) for k in env}
            os.environ.update(env)
            try:
                rc, err = run_case(argv, where)
            finally:
                for k, v in saved.items():
                    if v is None:
                        os.environ.pop(k)
                    else:
                        os.environ[k] = v
            prefix = "".join(f"{k}={v} " for k, v in env.items())
            shown = " ".join(a.format(tmp="RUN", plug="PLUG_CKPT") for a in argv)
            err = err.splitlines()[-1]  # the local Ray a RAY_CASE starts here logs its start on stderr first
            rows.append(f"| {what} | `{prefix}rapolicy {shown}` | {rc} | {err.replace(d, 'RUN').replace('|', '/')} |")
    out.write_text(TABLE_HEAD + "\n".join(rows) + "\n" + TABLE_TAIL)


TABLE_HEAD = """# Bad input: what was tried, what the user sees

Generated by `python -m tests.test_bad_input` from the cases of
`tests/test_bad_input.py`, each of which is also a test: exit status 2, one
line on stderr that names the problem (and the fix where there is one), no
traceback, nothing written or changed on disk. `RUN` is a scratch directory,
`PLUG_CKPT` a real plug-charger checkpoint.

| what was tried | command | exit | what the user sees |
| --- | --- | --- | --- |
"""

TABLE_TAIL = """
The two cases that the cluster refuses ran here on a local Ray of this
machine's CPUs (the suite's local Ray has 4).

Also covered elsewhere, with real files and processes: a resume of a run whose
budget is already spent (as it was, or with a lower limit) is refused in one
line, "cannot resume RUN: its budget is already spent (4 update groups done,
the budget is 4); extend it with --groups N (N > 4). Nothing was changed", its
`final_policy` and `summary.json` byte-identical; resumed with a larger budget
it goes on from the learner's checkpoint to a higher policy version; a damaged
replay file met by a resume is named on the driver's console ("replay: FILE is
unreadable (...); its episodes are skipped and the file is kept as
replay/damaged/..."), counted in `summary.json` (`replay_damaged_files`,
`replay_episodes_skipped`) and MLflow (`replay/episodes_skipped`), every other
episode loaded (`tests/test_faults.py`); every numeric flag of `train`, `sft`,
`eval`, `demos` and `finetune-encoder` given 0, -1, nan, inf or a huge value
either runs or is refused in one line (`tests/test_cli_numbers.py`); a
truncated or foreign Arrow shard in a replay directory is named and skipped with a warning, set
aside in `replay/damaged`, the rest loaded (`tests/test_replay.py`); a truncated demo episode file is named
(`tests/test_demos_cli.py`); a non-finite loss stops the learner with the last
good checkpoint kept and the reason logged, and rollout keeps its last good
weights (`tests/test_system.py`).
"""


if __name__ == "__main__":
    write_table(Path(__file__).resolve().parents[1] / "docs" / "BAD_INPUT.md")
