"""The main-table summary: paper order and names, the Human placeholder, missing runs, SR ordering,
paired comparisons against the reference and the tau p-value."""
import json
import math

import pytest

from avos_core import sweep
from avos_plugins.baselines import table


def metrics(agent, sr):
    g = {"n": 10, "SR": sr, "MSS": 30.0, "SPL": sr / 2, "NE": 50.0, "counters": {}}
    return {"agent": agent, "groups": {k: dict(g) for k in ("easy", "medium", "hard", "total")}, "n_episodes": 10}


def runs(pairs, root="/x"):
    return [{"label": f"agent={a}", "dir": f"{root}/{i}", "overrides": [f"agent={a}"], "error": None,
             "metrics": metrics(a, sr) if sr is not None else None} for i, (a, sr) in enumerate(pairs)]


def test_only_agent_sweeps_of_known_methods_get_the_table():
    assert table.is_main_table(runs([("re", 1.0), ("fbe", 2.0)]))
    assert not table.is_main_table(runs([("re", 1.0)]))
    assert not table.is_main_table(runs([("re", 1.0), ("spiral", 2.0)]))


def test_table_is_in_paper_order_with_human_first_and_missing_runs_named(tmp_path):
    rs = runs([("prpsearcher", 50.0), ("re", 5.0), ("stmr", None), ("fbe", 10.0)])
    rs[2]["error"] = "boom"
    out = table.write(tmp_path, rs)
    md = (tmp_path / "main_table.md").read_text()
    rows = [ln.split("|")[1].strip() for ln in md.split("## SR ordering")[0].splitlines() if ln.startswith("| ") and "Method" not in ln]
    assert rows == ["Human (not run)", "RE", "FBE", "STMR (missing)", "PRPSearcher"]  # no agent=human run (tests/test_web.py fills it)
    assert "STMR: missing (boom)" in md and table.HUMAN_NOTE in md
    assert "ours: PRPSearcher (50.0) > FBE (10.0) > RE (5.0)" in md
    assert out["tau"] == 1.0 and out["tau_p"] == pytest.approx(1 / 3)  # 3 methods: 1 of the 6 orders, two-sided
    assert "Kendall tau-b over the methods in both: 1.00 (two-sided p = 0.333)" in md
    assert (tmp_path / "main_table.csv").read_text().splitlines()[1].startswith("Human (not run),-")
    assert "\\begin{tabular}" in (tmp_path / "main_table.tex").read_text()
    assert (tmp_path / "main_table.png").stat().st_size > 1000


def test_kendall_tau_b_and_its_p_value():
    assert table.kendall_tau({"a": 3, "b": 2, "c": 1}, {"a": 30, "b": 20, "c": 10}) == pytest.approx((1.0, 1 / 3))
    assert table.kendall_tau({"a": 3, "b": 2, "c": 1}, {"a": 1, "b": 2, "c": 3}) == pytest.approx((-1.0, 1 / 3))
    five = {k: v for k, v in zip("abcde", range(5))}
    assert table.kendall_tau(five, five) == pytest.approx((1.0, 2 / 120))  # exact: 1 of 5! orders at each end
    tau, p = table.kendall_tau({"a": 2, "b": 1, "c": 1, "d": 0}, {"a": 4, "b": 3, "c": 2, "d": 1})
    assert tau == pytest.approx(5 / math.sqrt(5 * 6)) and 0 < p < 1  # a tie in ours: tau-b, not 1
    assert all(math.isnan(v) for v in table.kendall_tau({"a": 0, "b": 0, "c": 0}, {"a": 1, "b": 2, "c": 3}))
    assert all(math.isnan(v) for v in table.kendall_tau({"a": 1}, {"a": 1}))
    assert table.sr_order([("re", 0.0), ("fbe", 0.0), ("stmr", 5.0)]) == "STMR (5.0) > RE (0.0) = FBE (0.0)"


def write_results(run_dir, successes, errors=()):
    run_dir.mkdir(parents=True, exist_ok=True)
    lines = [{"task_id": str(i), "success": ok, "error": "X: y" if i in errors else None} for i, ok in enumerate(successes)]
    (run_dir / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in lines))


def test_main_table_has_paired_comparisons_against_prpsearcher(tmp_path):
    rs = runs([("re", 10.0), ("stmr", 40.0), ("prpsearcher", 50.0)], root=str(tmp_path))
    write_results(tmp_path / "0", [False] * 10)
    write_results(tmp_path / "1", [True, True, False, False, True, False, False, False, True, True], errors={9})
    write_results(tmp_path / "2", [True] * 5 + [False] * 5 + [True])  # task 10: not run by the others
    rs[1]["metrics"]["privileged_perception"] = True
    assert sweep.compare(rs) == "agent=prpsearcher"
    assert rs[2]["paired"] is None and rs[0]["paired"]["n"] == 10
    table.write(tmp_path, rs)
    md = (tmp_path / "main_table.md").read_text()
    section = md.split("## Paired comparisons")[1].split("##")[0]
    assert "Paired against PRPSearcher" in section
    rows = [ln for ln in section.splitlines() if ln.startswith("| ") and "Method" not in ln]
    # STMR: 3 of PRPSearcher's 5 shared, 1 alone (task 8; the errored task 9 is a failure), 2 only PRPSearcher
    assert rows[0].startswith("| RE | 10 | 0.0 | 50.0 | -50.0 [") and rows[0].endswith("| 0 | 5 | 0.0625 |")
    assert rows[1].startswith("| STMR† | 10 | 40.0 | 50.0 | -10.0 [") and rows[1].endswith("| 1 | 2 | 1 |")
    assert "| STMR† |" in md.split("## Paired")[0] and "† ground-truth perception" in md
