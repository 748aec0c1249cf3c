"""An episode's result is a function of (config, task, seed) only: not of the episode processes
(`runner.workers`), the threads (`runner.concurrency`), or what ran earlier in the same process
(a sweep in either order). Every agent config on 4 citysim tasks."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from avos_core.cli import group_options

SUPPORT = Path(__file__).resolve().parent / "support"
# agent=human waits for a person at each step: tests/test_web.py flies it through its page
AGENTS = [a for a in group_options("agent") if a != "human"]
TIMING = ("wall_time_s", "reset_time_s")


def _start(out: Path, agents: list[str], *overrides: str) -> subprocess.Popen:
    # the benchmark cache is the one every other test uses: generating citysim_mini afresh here
    # cost the suite 30-50 s and proves nothing about the runs
    env = dict(os.environ)
    env.pop("AVOS_LOAD_PLUGINS", None)
    return subprocess.Popen([sys.executable, str(SUPPORT / "repro_runs.py"), str(out), ",".join(agents), *overrides],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait(p: subprocess.Popen) -> None:
    stdout, stderr = p.communicate(timeout=600)
    assert p.returncode == 0, f"{p.args} failed ({p.returncode}):\n{stdout}\n{stderr[-4000:]}"


def _lines(run_dir: Path) -> list[str]:
    """results.jsonl without its timing fields, one canonical line per task, in task order."""
    recs = [json.loads(x) for x in (run_dir / "results.jsonl").read_text().splitlines() if x.strip()]
    for r in recs:
        for k in TIMING:
            r.pop(k, None)
    return sorted(json.dumps(r, sort_keys=True) for r in recs)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("repro")
    _wait(_start(root / "warm", ["random_walk"], "++dataset.limit=1"))  # generate the benchmark once
    # two at a time on a two-core machine: the sweep forward and the sweep backward with 4 threads
    forward = _start(root / "forward", AGENTS)
    backward = _start(root / "backward_c4", AGENTS[::-1], "++runner.concurrency=4")
    _wait(forward)
    _wait(backward)
    _wait(_start(root / "workers2", AGENTS, "++runner.workers=2"))
    return root


@pytest.mark.parametrize("agent", AGENTS)
def test_results_do_not_depend_on_workers_threads_or_sweep_order(runs, agent):
    ref = _lines(runs / "forward" / agent)
    assert len(ref) == 4 and not any(json.loads(x)["error"] for x in ref)
    for mode in ("backward_c4", "workers2"):
        other = _lines(runs / mode / agent)
        diff = [f"{a[:160]}\n  vs\n{b[:160]}" for a, b in zip(ref, other) if a != b]
        assert other == ref, f"{agent}: {mode} differs from the forward sweep on {len(diff)} task(s):\n" + "\n".join(diff[:2])
