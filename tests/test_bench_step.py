"""bench/bench_step.py runs: it composes configs the way the CLI does, so a change to the
CLI's composition that it does not follow shows up here, not as "not profiled" rows in `make bench`."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_the_step_profile_profiles_the_agents_it_is_given():
    env = {**os.environ, "LITELLM_LOCAL_MODEL_COST_MAP": "True"}
    out = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_step.py"), "--tasks", "1", "--agents", "re,prpsearcher"],
                         capture_output=True, text=True, env=env, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = {line.split("|")[1].strip(): line for line in out.stdout.splitlines() if line.startswith("| ")}
    assert "not profiled" not in out.stdout, out.stdout
    for agent in ("re", "prpsearcher"):
        cells = [c.strip() for c in rows[agent].strip("|").split("|")]
        assert int(cells[2]) > 0 and float(cells[-2]) > 0  # steps flown, a median step time
