"""Metrics on hand-built episodes with known answers."""
import math

import pytest

from avos_core import metrics as M


def rec(tid, diff, success, steps, path, opt, dist, cat="vehicle", error=None, **counters):
    return {"task_id": tid, "difficulty": diff, "category": cat, "success": success, "steps": steps,
            "path_length": path, "optimal_path_length": opt, "spl": M.spl(success, opt, path),
            "final_distance": dist, "protocol": "strict", "counters": counters, "error": error}


def test_spl_definition():
    assert M.spl(True, 30.0, 60.0) == pytest.approx(0.5)
    assert M.spl(True, 30.0, 20.0) == pytest.approx(1.0)  # shorter than optimal is capped at 1
    assert M.spl(False, 30.0, 30.0) == 0.0
    assert M.spl(True, None, 30.0) == 0.0


def test_groups_known_answers():
    records = [
        rec("1", "easy", True, 10, 40.0, 20.0, 5.0, N_theta=2),
        rec("2", "easy", False, 40, 100.0, 20.0, 80.0, N_theta=4),
        rec("3", "medium", True, 20, 50.0, 50.0, 10.0, cat="shop"),
        rec("4", "hard", False, 30, 30.0, 60.0, 120.0, cat="shop"),
        rec("5", "hard", True, 5, 0.0, 60.0, 0.0, error="RuntimeError: boom"),
    ]
    m = M.compute(records)
    easy, medium, hard, total = (m["groups"][g] for g in ("easy", "medium", "hard", "total"))
    assert easy["n"] == 2 and easy["SR"] == pytest.approx(50.0)
    assert easy["MSS"] == pytest.approx(25.0)
    assert easy["SPL"] == pytest.approx(25.0)  # (0.5 + 0) / 2
    assert easy["NE"] == pytest.approx(42.5)
    assert easy["counters"]["N_theta"] == pytest.approx(3.0)
    assert medium["SR"] == 100.0 and medium["SPL"] == pytest.approx(100.0)
    assert hard["n"] == 1 and hard["SR"] == 0.0  # the errored episode is left out
    assert total["n"] == 4 and total["SR"] == pytest.approx(50.0)
    assert total["MSS"] == pytest.approx(25.0)
    assert total["SPL"] == pytest.approx(37.5)
    assert total["NE"] == pytest.approx(53.75)
    assert m["n_errors"] == 1 and m["n_episodes"] == 5
    assert m["by_category"]["shop"]["n"] == 2 and m["by_category"]["vehicle"]["n"] == 2
    assert m["protocol"] == "strict"


def test_empty_group_renders_dashes():
    m = M.compute([rec("1", "easy", True, 10, 40.0, 20.0, 5.0)])
    assert m["groups"]["hard"]["SR"] is None
    md = M.render([("RE", m)], "md")
    assert "| RE |" in md and "-" in md.splitlines()[-1]


def test_table2_layout_in_every_format():
    m = M.compute([rec("1", "easy", True, 10, 40.0, 20.0, 5.0)])
    header = M.table_header()
    assert header[0] == "Method" and len(header) == 1 + 4 * 4
    assert header[1:5] == ["Easy SR", "Easy MSS", "Easy SPL", "Easy NE"]
    csv_text = M.render([("RE", m)], "csv")
    assert csv_text.splitlines()[0].split(",")[:3] == ["Method", "Easy SR", "Easy MSS"]
    tex = M.render([("RE", m)], "latex")
    assert "\\begin{tabular}" in tex and "RE" in tex and "100.00" in tex
    assert not math.isnan(m["groups"]["total"]["SPL"])
