"""bench/bench_main_table.py: its extrapolation to the 605 and the table it prints."""
import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("bench_main_table", ROOT / "bench" / "bench_main_table.py")
bmt = importlib.util.module_from_spec(spec)
spec.loader.exec_module(bmt)


def test_start_up_and_city_loads_count_once_and_the_flying_scales_with_the_tasks():
    recs = [{"wall_time_s": 10.0, "reset_time_s": 2.0, "steps": 40} for _ in range(10)]
    # 10 episodes on 2 workers: 40 s of flying per worker; the other 60 s of the 100 s run are fixed
    assert bmt.extrapolated_min(100.0, recs, workers=2, tasks=10) == pytest.approx((60.0 + 40.0 * 605 / 10) / 60.0)
    assert bmt.figures({"prpsearcher": (100.0, recs, {})}, type("A", (), {"workers": 2, "tasks": 10})())["step"] \
        == pytest.approx(200.0)  # (10 - 2) s over 40 steps


def test_the_bench_prints_the_speed_table_against_its_targets(tmp_path):
    env = {**os.environ, "LITELLM_LOCAL_MODEL_COST_MAP": "True"}
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_main_table.py"), "--tasks", "1", "--agents", "re",
                          "--renderers", "raster", "--frames", "2", "--workers", "1", "--out", str(tmp_path)],
                         capture_output=True, text=True, env=env, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = [line for line in out.stdout.splitlines() if line.startswith("| ")]
    assert rows[0] == "| figure | raster | target | met |"
    labels = [r.split("|")[1].strip() for r in rows[1:]]
    assert labels[0] == "frame time, largest scene" and labels[1].startswith("main-table step time")
    assert labels[2].startswith("`make run`") and labels[3] == "the 1-method main table on the 605 (min)"
    cells = {lab: [c.strip() for c in r.strip(" |").split("|")] for lab, r in zip(labels, rows[1:])}
    assert cells[labels[2]][1:] == ["-", "<= 15", "-"]  # make run is PRPSearcher's: not in this run
    assert float(cells[labels[3]][1]) > 0 and cells[labels[3]][-1] in ("yes", "no")
    assert cells[labels[1]][-1] in ("yes", "no") and cells[labels[0]][-1] in ("yes", "no")


def test_an_unknown_renderer_is_named_with_the_valid_ones():
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_main_table.py"), "--renderers", "opengl"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode != 0 and "--renderers: unknown opengl; valid: raster, raycast" in out.stderr
