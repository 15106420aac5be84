"""What an actor can be taught by the expert at all: SFT cells from many demos, offline (issue 43).

    python benchmarks/learning/sft_ceiling.py             # run the missing cells of sft_jobs.txt, record each
    python benchmarks/learning/sft_ceiling.py --render    # print the table the records give

Each line of sft_jobs.txt is ``NAME TASK SEED ARGS``: one `rapolicy sft --task TASK --seed SEED --trials 50 ARGS`
(the expert's noiseless demos of reset seeds 0..N-1, evaluation on the 50 unseen seeds), run in runs/ceil/NAME;
its record (records/sft/NAME.json) keeps what the table reads. A cell is a line's NAME less its "-seedK" suffix:
the SFT seeds (the actor's initialisation and batch order) of one setting. If no online learner can beat what the
expert's own demos teach an actor, the actor is what caps an online run, not the operator or the critic.
"""
from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
JOBS = HERE / "sft_jobs.txt"
RECORDS = HERE / "records" / "sft"


def jobs() -> list[tuple[str, str, int, list[str]]]:
    out = []
    for line in JOBS.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, task, seed, *args = line.split()
            out.append((name, task, int(seed), args))
    return out


def run_missing() -> None:
    for name, task, seed, args in jobs():
        if (RECORDS / f"{name}.json").exists():
            continue
        run_dir = ROOT / "runs" / "ceil" / name
        if not (run_dir / "sft.json").exists():
            subprocess.run([str(ROOT / ".venv/bin/rapolicy"), "sft", "--task", task, "--seed", str(seed),
                            "--trials", "50", "--run-dir", str(run_dir), "--quiet", *args], cwd=ROOT, check=True)
        record(name, task, seed, args, run_dir)


def record(name: str, task: str, seed: int, args: list[str], run_dir: Path) -> None:
    """The record of one finished SFT: its line, the actor's shape, the fit and the evaluation."""
    sft = json.loads((run_dir / "sft.json").read_text())
    actor = json.loads((run_dir / "policy" / "config.json").read_text())["policy"]["actor"]
    RECORDS.mkdir(parents=True, exist_ok=True)
    (RECORDS / f"{name}.json").write_text(json.dumps({
        "name": name, "task": task, "seed": seed, "args": args, "chunks": sft["chunks"], "steps": sft["sft"]["steps"],
        "actor": {k: actor[k] for k in ("hidden", "blocks", "chunk_len")}, "mse_after": sft["mse_after"],
        "successes": sft["eval"]["successes"], "trials": sft["eval"]["trials"]}) + "\n")


def cells() -> dict[str, list[dict]]:
    """The records by cell, in the jobs file's order."""
    out: dict[str, list[dict]] = {}
    for name, *_ in jobs():
        f = RECORDS / f"{name}.json"
        if f.exists():
            out.setdefault(re.sub(r"-seed\d+$", "", name), []).append(json.loads(f.read_text()))
    return out


def table() -> list[str]:
    lines = ["| SFT cell (sft_jobs.txt) | task | `rapolicy sft` arguments | actor (width x depth, chunk) | chunks | "
             "success / 50 per SFT seed | mean ± sd |", "|" + " --- |" * 7]
    for cell, got in cells().items():
        wins = [r["successes"] for r in got]
        a = got[0]["actor"]
        sd = f" ± {statistics.stdev(wins):.1f}" if len(wins) > 1 else " (one seed: a reading)"
        lines.append(f"| {cell} | {got[0]['task']} | `{' '.join(got[0]['args'])}` | {a['hidden']} x {a['blocks']}, "
                     f"{a['chunk_len'] or 'H'} | {got[0]['chunks']} | {', '.join(map(str, wins))} | "
                     f"{statistics.mean(wins):.1f}{sd} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--render", action="store_true", help="only print the table the records give")
    if not ap.parse_args().render:
        run_missing()
    print("\n".join(table()))


if __name__ == "__main__":
    main()
