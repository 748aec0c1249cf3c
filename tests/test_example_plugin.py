"""The example third-party package in docs/examples/ installs with pip and is usable from config."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, read_jsonl, run_avos

EXAMPLE = ROOT / "docs" / "examples" / "avos-example-planner"


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """pip-install the example into its own target dir (not the shared venv), as a wheel build."""
    target = tmp_path_factory.mktemp("site")
    p = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                        "--no-index", "--target", str(target), str(EXAMPLE)], capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    assert list(target.glob("avos_spiral-0.2.0.dist-info"))
    return target


def test_installed_plugin_is_listed(installed):
    env = dict(os.environ, PYTHONPATH=str(installed))
    env.pop("AVOS_LOAD_PLUGINS", None)
    p = subprocess.run([str(Path(sys.executable).parent / "avos-plugins"), "--json"], env=env, capture_output=True,
                       text=True)
    infos = {i["name"]: i for i in json.loads(p.stdout)}
    assert infos["spiral"]["distribution"] == "avos-spiral" and infos["spiral"]["version"] == "0.2.0"
    assert infos["spiral"]["registers"] == {"planner": ["spiral"]}


def test_installed_plugin_runs_from_config(installed, boxes_tasks, tmp_path):
    out = tmp_path / "run"
    p = run_avos("simulator=boxes", "dataset=boxes_tasks", "agent=spiral", "agent.planner.leg=2", "~llm", "~segmenter",
                 "runner.progress=false", "dataset.limit=2", f"hydra.run.dir={out}", tasks=boxes_tasks,
                 env={"PYTHONPATH": str(installed)})
    assert p.returncode == 0, p.stderr
    recs = read_jsonl(out / "results.jsonl")
    assert [r["agent"] for r in recs] == ["spiral", "spiral"]
    actions = [t["action"] for t in recs[0]["trace"]]
    assert actions[:6] == ["Go Forward", "Go Forward", "Turn Left", "Go Forward", "Go Forward", "Turn Left"]
    assert recs[0]["counters"]["spiral_legs"] >= 2


def test_without_the_package_the_option_is_unknown(boxes_tasks):
    p = run_avos("simulator=boxes", "dataset=boxes_tasks", "agent=spiral", "~llm", "~segmenter", tasks=boxes_tasks)
    assert p.returncode == 2 and "agent=spiral" in p.stderr and "valid agent options" in p.stderr
