"""Shared fixtures: the boxes test world, and running the `avos` CLI in a subprocess."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SUPPORT = Path(__file__).resolve().parent / "support"
sys.path.insert(0, str(SUPPORT))
os.environ["LITELLM_LOCAL_MODEL_COST_MAP"] = "True"

import avos_testkit  # noqa: E402


@pytest.fixture
def boxes_tasks(tmp_path: Path) -> Path:
    """A 6-task file for the boxes world."""
    return avos_testkit.write_task_file(tmp_path / "tasks", 6)


def avos_cmd(*args: str) -> list[str]:
    return [sys.executable, str(SUPPORT / "run_avos.py"), *args]


def run_avos(*args: str, tasks: Path | None = None, env: dict | None = None, timeout: float = 300,
             check: bool = False) -> subprocess.CompletedProcess:
    """`avos ARGS` with the test plugin registered; returns the finished process."""
    e = dict(os.environ)
    e.pop("AVOS_LOAD_PLUGINS", None)
    if tasks is not None:
        e["AVOS_TEST_TASKS"] = str(tasks)
    e.update(env or {})
    p = subprocess.run(avos_cmd(*args), cwd=ROOT, env=e, capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise AssertionError(f"avos {' '.join(args)} failed ({p.returncode}):\n{p.stdout}\n{p.stderr}")
    return p


def read_jsonl(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


BOXES_ARGS = ("simulator=boxes", "dataset=boxes_tasks", "agent=random_walk", "~llm", "~segmenter", "runner.progress=false")
