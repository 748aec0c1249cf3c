"""Multirun sweeps: one summary table and plot per sweep, failed members listed as missing."""
import json
import subprocess
import sys
from pathlib import Path

from conftest import BOXES_ARGS, run_avos


def test_sweep_summary_with_a_failed_member(boxes_tasks, tmp_path):
    sweep = tmp_path / "sweep"
    p = run_avos("-m", *BOXES_ARGS, "dataset.limit=2", "agent.planner.clearance=1.0,2.0,wide",
                 f"hydra.sweep.dir={sweep}", tasks=boxes_tasks)
    assert p.returncode == 0, p.stderr
    for ext in ("md", "csv", "tex", "json", "png"):
        assert (sweep / f"summary.{ext}").exists(), ext
    summary = json.loads((sweep / "summary.json").read_text())
    labels = [r["label"] for r in summary["runs"]]
    assert labels == ["agent.planner.clearance=1.0", "agent.planner.clearance=2.0", "agent.planner.clearance=wide"]
    assert summary["runs"][0]["metrics"]["n_episodes"] == 2
    assert len(summary["missing"]) == 1 and "clearance=wide" in summary["missing"][0]
    md = (sweep / "summary.md").read_text()
    assert "| agent.planner.clearance=1.0 |" in md and "Missing runs" in md
    # the standalone command rewrites the same summary
    (sweep / "summary.md").unlink()
    exe = Path(sys.executable).parent / "avos-summarize"
    q = subprocess.run([str(exe), str(sweep)], capture_output=True, text=True)
    assert q.returncode == 0 and (sweep / "summary.md").read_text() == md


def test_summarize_rejects_a_missing_dir(tmp_path):
    exe = Path(sys.executable).parent / "avos-summarize"
    q = subprocess.run([str(exe), str(tmp_path / "nope")], capture_output=True, text=True)
    assert q.returncode == 2 and "not a directory" in q.stderr
