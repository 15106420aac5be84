"""``rapolicy sweep --jobs FILE``: a jobs file's cells end to end, each a real `rapolicy train` process with its own
local Ray and MLflow store; finished cells skipped on a rerun; their records render (benchmarks/learning)."""

from __future__ import annotations

import contextlib
import io
import json
import sys
from pathlib import Path

import pytest

from rapolicy_ray.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "learning"))
import headline  # noqa: E402

JOBS = """# A two-cell debug experiment. Prediction: both cells finish their 4 update groups (written before they ran).
a-s0 plug-charger 0 --groups 4
a-s1 plug-charger 1 --groups 4
"""


def sweep(*argv) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        rc = main(["sweep", *argv])
    return rc, out.getvalue()


@pytest.mark.slow  # two training runs, each its own process and Ray
def test_a_jobs_file_runs_its_cells_skips_them_on_a_rerun_and_its_records_render(tmp_path):
    jobs = tmp_path / "debugexp.txt"
    jobs.write_text(JOBS)
    args = ["--jobs", str(jobs), "--run-root", str(tmp_path / "runs"), "--records", str(tmp_path / "records"),
            "--preset", "debug", "--concurrent", "1"]
    rc, out = sweep(*args)
    print(out)
    assert rc == 0 and "2 finished, 0 skipped, 0 failed" in out, out
    # Each cell is recorded when it finishes, not when the sweep does (a sweep cut off keeps what it finished).
    assert out.index("record ") < out.index("start a-s1"), out
    for name, seed in (("a-s0", 0), ("a-s1", 1)):
        summary = json.loads((tmp_path / "runs" / name / "run" / "summary.json").read_text())
        assert summary["groups"] == 4 and summary["seed"] == seed
        assert (tmp_path / "runs" / name / "mlflow.db").is_file()  # each cell its own store
        record = json.loads((tmp_path / "records" / "debugexp" / f"{name}.json").read_text())
        assert record["final_success"] == summary["final_success"] and "critic/adv_std" in record["instruments"]
    # A rerun starts nothing: both are finished.
    rc, out = sweep(*args)
    assert rc == 0 and "0 finished, 2 skipped, 0 failed" in out and "start " not in out, out
    # A fresh checkout has the records and not the runs: the recorded cells are finished there too.
    rc, out = sweep(*[str(tmp_path / "elsewhere") if a == str(tmp_path / "runs") else a for a in args])
    assert rc == 0 and "0 finished, 2 skipped, 0 failed" in out and "its record is" in out, out
    assert not (tmp_path / "elsewhere").exists()
    # The records render as the committed ones do: a cell of two seeds is a reading, and says so.
    mean, _, seeds = headline.cell(headline.runs("debugexp/a-s*", tmp_path / "records"))
    assert seeds == 2 and headline.text((mean, 0.0, seeds)).endswith(": a reading)")
    # --cells runs only the cells it names: a-s0, unfinished again, is not started for a-s1's glob.
    (tmp_path / "runs" / "a-s0" / "run" / "summary.json").unlink()
    (tmp_path / "records" / "debugexp" / "a-s0.json").unlink()
    rc, out = sweep(*args, "--cells", "a-s1")
    assert rc == 0 and "0 finished, 1 skipped, 0 failed" in out and "a-s0" not in out, out


def test_cells_that_match_nothing_are_refused_with_the_files_cells(tmp_path):
    jobs = tmp_path / "debugexp.txt"
    jobs.write_text(JOBS)
    rc, out = sweep("--jobs", str(jobs), "--run-root", str(tmp_path / "runs"), "--preset", "debug", "--cells", "b-*")
    assert rc == 2 and "--cells 'b-*' matches no cell of" in out and "its cells are a-s0, a-s1" in out, out
    assert not (tmp_path / "runs").exists()
    rc, out = sweep("--tasks", "plug-charger", "--cells", "a-*")
    assert rc == 2 and "--cells picks a jobs file's cells: give --jobs FILE, or drop --cells" in out, out


def test_a_bad_line_is_refused_by_number_before_any_cell_runs(tmp_path):
    jobs = tmp_path / "bad.txt"
    jobs.write_text(JOBS + "b-s0 plug-charger 0 --set learner.lrr=1e-4\n")
    rc, out = sweep("--jobs", str(jobs), "--run-root", str(tmp_path / "runs"), "--preset", "debug")
    assert rc == 2 and "bad.txt line 4 (b-s0): unknown config key in learner 'lrr'" in out, out
    assert not (tmp_path / "runs").exists()
    jobs.write_text("a plug-charge 0\n")
    rc, out = sweep("--jobs", str(jobs), "--run-root", str(tmp_path / "runs"))
    assert rc == 2 and "line 1 (a): unknown task 'plug-charge'" in out, out
