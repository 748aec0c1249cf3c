"""The main-table summary: paper order and names, the Human placeholder, missing runs, SR ordering."""
import math

from plugins.baselines import table


def metrics(agent, sr):
    g = {"n": 10, "SR": sr, "MSS": 30.0, "SPL": sr / 2, "NE": 50.0, "counters": {}}
    return {"agent": agent, "groups": {k: dict(g) for k in ("easy", "medium", "hard", "total")}, "n_episodes": 10}


def runs(pairs):
    return [{"label": f"agent={a}", "dir": f"/x/{i}", "overrides": [f"agent={a}"], "error": None,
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
    assert rows == ["Human", "RE", "FBE", "STMR (missing)", "PRPSearcher"]
    assert "STMR: missing (boom)" in md and table.HUMAN_NOTE in md
    assert "ours: PRPSearcher (50.0) > FBE (10.0) > RE (5.0)" in md
    assert out["tau"] == 1.0
    assert (tmp_path / "main_table.csv").read_text().splitlines()[1].startswith("Human,-")
    assert "\\begin{tabular}" in (tmp_path / "main_table.tex").read_text()
    assert (tmp_path / "main_table.png").stat().st_size > 1000


def test_kendall_tau_counts_ties_as_neither():
    assert table.kendall_tau({"a": 3, "b": 2, "c": 1}, {"a": 30, "b": 20, "c": 10}) == 1.0
    assert table.kendall_tau({"a": 3, "b": 2, "c": 1}, {"a": 1, "b": 2, "c": 3}) == -1.0
    assert table.kendall_tau({"a": 0, "b": 0, "c": 0}, {"a": 1, "b": 2, "c": 3}) == 0.0
    assert math.isnan(table.kendall_tau({"a": 1}, {"a": 1}))
    assert table.sr_order([("re", 0.0), ("fbe", 0.0), ("stmr", 5.0)]) == "STMR (5.0) > RE (0.0) = FBE (0.0)"
