"""``ray job submit`` against a real Ray head on loopback: the cluster path of a user, end to end.

A head started by ``ray start --head --block`` in a child process (stopping it
stops only that cluster: ``ray stop`` would also kill the test session's own
local Ray), the debug training job submitted with ``--working-dir`` as the
docs say, SUCCEEDED awaited, and the job's MLflow run checked.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import re
import subprocess
import sys
import time
from pathlib import Path

import mlflow
import pytest

from tests.s3 import free_port


ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def wait_for_port(port: int, timeout_s: float) -> None:
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.5)
    raise TimeoutError(f"nothing listening on 127.0.0.1:{port} after {timeout_s} s")


#: An error-level log line: glog's "[date time E pid tid]" (Ray's C++ core) or a Python logger's ERROR.
ERROR_LINE = re.compile(r"\[\d{4}-\d\d-\d\d [\d:,.]+ E \d+ \d+\]|\bERROR\b")


def agent_log_tail(temp_dir: Path) -> str:
    logs = sorted(temp_dir.glob("session_*/logs/dashboard_agent.log"))
    return logs[-1].read_text()[-2000:] if logs else "(no dashboard_agent.log)"


@pytest.mark.slow  # a training run or its own Ray head: the whole suite, not make test-fast
def test_ray_job_submit_runs_the_training_job_on_a_loopback_head(tmp_path):
    # The agent's HTTP port is fixed (52365) by default: with the test session's own local Ray already
    # holding it, the second cluster's job agent cannot bind and every submit says "No available agent".
    gcs, dash, agent = free_port(), free_port(), free_port()
    temp_dir = Path("/tmp") / f"rapolicy-head-{os.getpid()}"  # short: Ray's socket paths must fit 107 bytes
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env["PATH"] = f"{BIN}{os.pathsep}{env.get('PATH', '')}"
    head = subprocess.Popen([str(BIN / "ray"), "start", "--head", "--block", "--node-ip-address=127.0.0.1",
                             f"--port={gcs}", f"--dashboard-port={dash}", "--dashboard-host=127.0.0.1",
                             f"--dashboard-agent-listen-port={agent}", f"--temp-dir={temp_dir}",
                             "--num-cpus=2", "--disable-usage-stats"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        wait_for_port(dash, 240)  # a loaded 2-core machine (training beside the suite) took over 90 s
        uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
        cmd = [str(BIN / "ray"), "job", "submit", "--address", f"http://127.0.0.1:{dash}", "--working-dir", str(ROOT),
               "--", sys.executable, "jobs/train.py", "--task", "pick-banana", "--preset", "debug",
               "--run-dir", str(tmp_path / "run"), "--mlflow-uri", uri, "--experiment", "job-submit", "--quiet"]
        deadline = time.time() + 300  # beside two training runs the agent took over 120 s to come up
        while True:
            r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, check=False)
            out = r.stdout + r.stderr
            # The dashboard answers before its job agent is up on a slow machine: the CLI says to try again,
            # or (on a loaded one) the submit request's connection is dropped before any job was created.
            dropped = "Connection aborted" in out and "submitted successfully" not in out
            # Beside training runs (their Ray processes take ports too) the dashboard's HTTP server can refuse
            # for a while after its port first answered.
            refused = "Failed to connect to Ray at address" in out and "submitted successfully" not in out
            if "No available agent" not in out and not dropped and not refused:
                break
            assert time.time() < deadline, (f"the job agent never came up; the last submit said:\n{out[-800:]}\n"
                                            f"its log:\n{agent_log_tail(temp_dir)}")
            time.sleep(3)
        assert r.returncode == 0 and "succeeded" in out.lower(), out[-4000:]  # the CLI: "Job ... succeeded"
        # A user reads an error-level line as a failure: neither Ray (glog "E", Python "ERROR") nor the project
        # may print one on a run that succeeded.
        errors = [line for line in out.splitlines() if ERROR_LINE.search(line)]
        assert not errors, "\n".join(errors[:5])
        # Written to a file, progress is a line per interval, not thousands of carriage-return updates.
        assert "\r" not in out and len(out.splitlines()) < 400, len(out.splitlines())
    finally:
        os.killpg(head.pid, signal.SIGTERM)  # the head and the processes it started, nothing else
        head.wait(timeout=60)
        shutil.rmtree(temp_dir, ignore_errors=True)
    # The job logged one finished MLflow run with its metrics, and its run directory is where it was told.
    mlflow.set_tracking_uri(uri)
    runs = mlflow.search_runs(experiment_names=["job-submit"])
    assert len(runs) == 1 and runs.iloc[0]["status"] == "FINISHED"
    client = mlflow.tracking.MlflowClient()
    rid = runs.iloc[0]["run_id"]
    assert client.get_metric_history(rid, "loss/q") and client.get_metric_history(rid, "eval/success_rate")
    assert (tmp_path / "run" / "summary.json").exists() and any((tmp_path / "run" / "replay").glob("**/*.arrow"))
