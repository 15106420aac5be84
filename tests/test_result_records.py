"""RESULTS.md's generated blocks survive a machine without the runs (benchmarks/learning/records.py)."""

import json
import re
import shutil
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks" / "learning"))
import records  # noqa: E402

BLOCK = """<!-- BEGIN x -->

| cell | task | mean |
| --- | --- | --- |
| plug-a | plug-charger | 31.3 |
| plug-b | plug-charger | 12.0 |

| cell | seeds | ESS |
| --- | --- | --- |
| plug-a | 3 | 0.87 |

![fig](images/x.png)
<!-- END x -->"""


def test_rows_without_runs_are_kept_in_the_job_order_and_new_ones_replace_old():
    old = records.table_rows(BLOCK)
    assert [list(t) for t in old] == [["plug-a", "plug-b"], ["plug-a"]]
    fresh = "| cell | task | mean |\n| --- | --- | --- |\n| plug-b | plug-charger | 20.0 |\n| plug-c | plug-charger | 5.0 |"
    table, kept = records.merge(fresh, old[0], ["plug-a", "plug-b", "plug-c"])
    assert kept == ["plug-a"]
    assert table.splitlines()[2:] == ["| plug-a | plug-charger | 31.3 |", "| plug-b | plug-charger | 20.0 |",
                                      "| plug-c | plug-charger | 5.0 |"]
    header_only = "| cell | task | mean |\n| --- | --- | --- |"
    assert records.merge(header_only, {}, ["plug-a"]) == (header_only, [])


def test_a_run_read_once_is_read_again_from_its_record_after_its_directory_is_gone(tmp_path, monkeypatch):
    monkeypatch.setattr(records, "RECORDS", tmp_path / "records")
    run = tmp_path / "runs" / "cell-s0" / "run"
    run.mkdir(parents=True)
    history = [{"robot_total_s": 10.0 * i, "intervened": i % 2 == 0, "autonomous": i % 2 == 1, "takeovers": ["far"],
                "online_s": 1.0, "steps": 40} for i in range(5)]
    summary = {"seed": 0, "mode": "concurrent", "final_success": [30, 50], "sft_success": [11, 50], "groups": 900,
               "robot_s": 1800.0, "periodic_eval": [{"robot_s": 60.0, "successes": 4, "trials": 20}],
               "episodes_history": history, "mlflow_run_id": "abc", "config": {"big": list(range(100))}}
    (run / "summary.json").write_text(json.dumps(summary))
    calls = []
    got = records.load_run("clip", "cell-s0", run, lambda s, d: calls.append(d) or {"actor/weight_ess": 0.87})
    assert got["final_success"] == [30, 50] and got["instruments"] == {"actor/weight_ess": 0.87} and calls == [run]
    shutil.rmtree(tmp_path / "runs")
    again = records.load_run("clip", "cell-s0", run, lambda s, d: 1 / 0)  # instruments come from the record
    assert again["from_record"] and again["instruments"] == {"actor/weight_ess": 0.87}
    for key in ("seed", "final_success", "sft_success", "groups", "robot_s", "periodic_eval"):
        assert again[key] == summary[key], key
    assert again["episodes_history"] == [{k: h[k] for k in ("robot_total_s", "intervened", "autonomous", "takeovers")}
                                         for h in history]
    assert "config" not in again and records.load_run("clip", "other-s0", run, lambda s, d: {}) is None


def test_a_row_re_rendered_from_other_seeds_keeps_its_earlier_line_until_those_seeds_are_back():
    head = "| cell | task | seeds | mean |\n| --- | --- | --- | --- |\n"
    before = records.table_rows(head + "| plug-a | plug-charger | 0,1 | 0.0 |")[0]
    fresh = records.table_rows(head + "| plug-a | plug-charger | 2 | 1.0 |")[0]
    earlier = records.earlier_rows(fresh, before)
    table, kept = records.merge(head + fresh["plug-a"], before, ["plug-a"], earlier)
    assert earlier == {"plug-a"} and kept == []
    assert table.splitlines()[2:] == ["| plug-a | plug-charger | 2 | 1.0 |",
                                      "| plug-a (earlier seeds, runs not kept) | plug-charger | 0,1 | 0.0 |"]
    again = records.table_rows(table)[0]  # rendered again from the same runs: the same table
    assert records.merge(head + fresh["plug-a"], again, ["plug-a"], records.earlier_rows(fresh, again))[0] == table
    all_back = records.table_rows(head + "| plug-a | plug-charger | 0,1,2 | 0.3 |")[0]
    assert records.earlier_rows(all_back, again) == set()


def _run(seed, final, start, takeovers_per_episode, robot_min=30):
    """A finished run as the renderers read it: one episode a robot minute, each with its take-overs."""
    history = [{"robot_total_s": 60.0 * k + 30, "intervened": bool(t), "autonomous": not t,
                "takeovers": [{"reason": "dropped"}] * t} for k, t in enumerate(takeovers_per_episode)]
    return {"seed": seed, "final_success": [final, 50], "sft_success": [start, 50], "robot_s": 60.0 * robot_min,
            "episodes_history": history}


def test_table_one_puts_each_task_in_order_with_its_methods_and_interventions():
    import table_one

    got = {("wipe-whiteboard", "rapolicy"): [_run(0, 10, 5, [1] * 30), _run(1, 20, 5, [0] * 30)],
           ("plug-charger", "hg-dagger"): [_run(0, 30, 39, [2] * 5 + [0] * 25)],
           ("plug-charger", "rapolicy"): [_run(0, 44, 39, [0] * 30)]}
    rows = table_one.table(got).splitlines()[2:]
    assert [r.split("|")[1].strip() for r in rows] == ["plug-charger", "wipe-whiteboard"]
    plug, wipe = (r.split("|")[1:-1] for r in rows)
    assert [c.strip() for c in plug[:4]] == ["plug-charger", "39", "30.0 (30)", "44.0 (44)"]
    assert plug[4].strip() == "10 / 0" and plug[5].strip() == "100% / 0%"  # 5 episodes of 2 in the first 5 min
    assert [c.strip() for c in wipe[2:5]] == ["—", "15.0 (10, 20)", "— / 15"]


def test_table_two_has_a_row_per_prompt_and_the_start_every_cell_shares():
    import table_two

    def run(seed, finals):
        r = _run(seed, sum(finals), 25, [1, 0])
        r["sft_per_prompt"] = [["lemon", 6, 10], ["stack", 1, 10]]
        r["sft_success"] = [7, 20]
        r["final_per_prompt"] = [["lemon", finals[0], 10], ["stack", finals[1], 10]]
        return r

    got = {"rapolicy": [run(0, [8, 2]), run(1, [9, 3])]}
    rows = [r.split("|")[1:-1] for r in table_two.table(got).splitlines()[2:]]
    assert [[c.strip() for c in r] for r in rows] == [
        ["lemon", "6 / 10", "—", "8.5 / 10 (8, 9)"], ["stack", "1 / 10", "—", "2.5 / 10 (2, 3)"],
        ["all", "7 / 20", "—", "11.0 / 20 (10, 12)"], ["take-overs a run", "", "—", "1"]]
    assert table_two.table({}) == "(no finished runs yet)"


def test_the_results_page_is_what_the_records_give():
    """docs/RESULTS.md's tables, verdicts and registered predictions are rendered from the records (current.py)."""
    import current

    assert current.main(["--check"]) == 0, "run: python benchmarks/learning/current.py"
    page = current.RESULTS.read_text()
    assert all(current.markers(name)[0] in page for name in current.BLOCKS)
    # Every registered prediction quoted is judged: Table I, Table II, operators, vision, and the critic's so far.
    assert page.count("Registered before the cells ran") == page.count("**Held.**") + page.count("**Failed.**") >= 4
    assert len(page.splitlines()) <= 400


def test_readmes_results_table_is_what_the_records_give():
    """README's table is rendered from the committed records (benchmarks/learning/headline.py): a number typed into
    it by hand, or a record changed without re-rendering, fails here."""
    import headline

    assert headline.main(["--check"]) == 0, "run: python benchmarks/learning/headline.py"
    block = headline.block_of((Path(__file__).resolve().parents[1] / "README.md").read_text())
    assert block.count("\n| ") == 2 + len(headline.ROWS)  # header, rule and one line per comparison
    # The rule itself: a difference within the larger seed spread is not a finding, nor anything of < 3 seeds.
    assert headline.verdict((43.3, 2.5, 3), (42.7, 1.5, 3), "higher", "lower") == "within the seed spread"
    assert headline.verdict((43.3, 2.5, 3), (33.3, 6.4, 3), "higher", "lower") == "higher"
    assert headline.verdict((43.0, 0.1, 1), (33.0, 0.1, 3), "higher", "lower") == "a reading (fewer than 3 seeds)"


#: A success result as the pages quote one: "34.3/50", "12 of 50", "7/20", "88/150", or a mean moved "26.7 -> 32.7".
RESULT_QUOTE = re.compile(r"\b\d+(?:\.\d+)?\s*(?:/|of)\s*(?:10|20|50|150)\b|\b\d+\.\d\s*(?:->|against)\s*\d+\.\d\b")


def unrendered(text_: str) -> str:
    """``text_`` without its generated blocks (checked against the records above) and its code, fenced or inline
    (what a command prints, as an example of its format)."""
    text_ = re.sub(r"<!-- BEGIN .*?<!-- END [^>]*-->", "", text_, flags=re.S)
    return re.sub(r"`[^`]*`", "", re.sub(r"```.*?```", "", text_, flags=re.S))


def test_departures_and_readme_quote_no_result_the_records_do_not_render():
    """A result in README or DEPARTURES is the rendered block's (test above) or a pointer to RESULTS' tables; a
    number typed beside them could differ from the records, so none is. The paper's own percentages are not
    results of this project and do not match the pattern (no denominator)."""
    root = Path(__file__).resolve().parents[1]
    for page in ("README.md", "docs/DEPARTURES.md"):
        found = RESULT_QUOTE.findall(unrendered((root / page).read_text()))
        assert not found, f"{page} quotes results by hand: {found}; point to docs/RESULTS.md's table instead"
    assert RESULT_QUOTE.findall("reads 34.3/50, then 12 of 50, 88/150; 26.7 -> 32.7") == [
        "34.3/50", "12 of 50", "88/150", "26.7 -> 32.7"]
