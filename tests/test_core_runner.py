"""The episode runner end to end on the boxes world: results, metrics, resume, refusal to mix."""
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from conftest import BOXES_ARGS, ROOT, avos_cmd, read_jsonl, run_avos


def test_run_writes_results_and_metrics(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    p = run_avos(*BOXES_ARGS, f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    recs = read_jsonl(out / "results.jsonl")
    assert sorted(r["task_id"] for r in recs) == [str(i) for i in range(1, 7)]
    for r in recs:
        assert r["protocol"] == "strict" and r["agent"] == "random_walk"
        assert 1 <= r["steps"] <= 12  # the scene's step_all
        assert len(r["trace"]) == r["steps"]
        assert r["trace"][0]["action"] in {"Go Up", "Go Down", "Turn Left", "Turn Right", "Go Forward", "Go Left",
                                           "Go Right", "Stop"}
    m = json.loads((out / "metrics.json").read_text())
    assert m["n_episodes"] == 6 and m["groups"]["total"]["n"] == 6
    assert {"easy", "medium", "hard", "total"} <= set(m["groups"])
    assert (out / "metrics.md").read_text().startswith("# random_walk")
    assert "Total SR" in p.stderr + p.stdout or "total" in (p.stderr + p.stdout).lower()


def test_limit_and_filters(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    run_avos(*BOXES_ARGS, "dataset.limit=2", "dataset.difficulty=hard", f"hydra.run.dir={out}", tasks=boxes_tasks,
             check=True)
    recs = read_jsonl(out / "results.jsonl")
    assert [r["difficulty"] for r in recs] == ["hard", "hard"]


def test_resume_after_sigkill_runs_each_episode_once(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, AVOS_TEST_TASKS=str(boxes_tasks))
    env.pop("AVOS_LOAD_PLUGINS", None)
    # a slow simulator so the kill lands mid-run
    args = [*BOXES_ARGS, "simulator.delay_s=0.05", f"hydra.run.dir={out}"]
    proc = subprocess.Popen(avos_cmd(*args), cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = out / "results.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and not (results.exists() and len(read_jsonl(results)) >= 2):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    before = read_jsonl(results)
    assert 2 <= len(before) < 6, "the kill should land mid-run"
    run_avos(*args, tasks=boxes_tasks, check=True)
    after = read_jsonl(results)
    ids = [r["task_id"] for r in after]
    assert sorted(ids) == [str(i) for i in range(1, 7)] and len(ids) == len(set(ids))
    assert after[: len(before)] == before  # finished episodes are kept as they were


def _stat(pid: int) -> list[str]:
    """state, ppid, ... of a process from /proc (empty when it is gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return []


def _alive(pid: int) -> bool:
    return bool(_stat(pid)) and _stat(pid)[0] != "Z"


def _children(pid: int) -> list[int]:
    return [int(p.name) for p in Path("/proc").glob("[0-9]*") if _stat(int(p.name))[1:2] == [str(pid)] and _alive(int(p.name))]


def test_workers_end_when_their_driver_is_killed(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, AVOS_TEST_TASKS=str(boxes_tasks))
    env.pop("AVOS_LOAD_PLUGINS", None)
    args = [*BOXES_ARGS, "simulator.delay_s=0.2", "runner.workers=2", f"hydra.run.dir={out}"]
    proc = subprocess.Popen(avos_cmd(*args), cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = out / "results.jsonl"
    deadline = time.time() + 120
    while time.time() < deadline and not (results.exists() and read_jsonl(results)):
        time.sleep(0.05)
    workers = [c for c in _children(proc.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_bytes().decode(errors="replace")]
    assert len(workers) == 2, workers
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.time() + 20
    while time.time() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.1)
    alive = [w for w in workers if _alive(w)]
    for w in alive:
        os.kill(w, signal.SIGKILL)
    assert not alive, f"workers {alive} outlived their driver"


def test_different_config_in_same_run_dir_is_refused(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    run_avos(*BOXES_ARGS, "dataset.limit=1", f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    before = (out / "results.jsonl").read_bytes()
    p = run_avos(*BOXES_ARGS, "dataset.limit=1", "agent.planner.seed=7", f"hydra.run.dir={out}", tasks=boxes_tasks)
    assert p.returncode != 0
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and "different config" in err[0] and "hydra.run.dir" in err[0], p.stderr
    assert (out / "results.jsonl").read_bytes() == before
    # result-neutral options (progress bar, workers) do not count as a different config
    run_avos(*BOXES_ARGS, "dataset.limit=2", "runner.progress=true", f"hydra.run.dir={out}", tasks=boxes_tasks,
             check=True)


def test_episode_error_is_recorded_and_run_continues(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    p = run_avos(*BOXES_ARGS, "simulator.fail_on_task=2", f"hydra.run.dir={out}", tasks=boxes_tasks)
    assert p.returncode == 4, p.stderr  # every task ran, one errored: not a clean run
    recs = {r["task_id"]: r for r in read_jsonl(out / "results.jsonl")}
    assert len(recs) == 6
    assert "boom on 2" in recs["2"]["error"] and not recs["1"]["error"]
    assert json.loads((out / "metrics.json").read_text())["n_errors"] == 1
    assert "1 episode(s) ended with an error" in p.stderr
    # retry_errors re-runs only the failed episode
    run_avos(*BOXES_ARGS, "runner.retry_errors=true", f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    recs2 = read_jsonl(out / "results.jsonl")
    assert len(recs2) == 6 and not any(r["error"] for r in recs2)


def test_workers_match_single_process(boxes_tasks, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    run_avos(*BOXES_ARGS, f"hydra.run.dir={a}", tasks=boxes_tasks, check=True)
    run_avos(*BOXES_ARGS, "runner.workers=2", f"hydra.run.dir={b}", tasks=boxes_tasks, check=True)

    def key(path):
        return {r["task_id"]: (r["steps"], r["success"], [t["pose"] for t in r["trace"]])
                for r in read_jsonl(path / "results.jsonl")}

    assert key(a) == key(b)


def test_reference_protocol_is_recorded(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    run_avos(*BOXES_ARGS, "runner.protocol=reference", f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    m = json.loads((out / "metrics.json").read_text())
    assert m["protocol"] == "reference"
    assert all(r["protocol"] == "reference" for r in read_jsonl(out / "results.jsonl"))


def test_a_run_stopped_early_exits_3_and_resumes(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    p = run_avos(*BOXES_ARGS, "simulator.fail_on_task=1", "runner.max_episode_errors=1", f"hydra.run.dir={out}",
                 tasks=boxes_tasks)
    assert p.returncode == 3, p.stderr
    assert "run stopped early" in p.stderr and f"hydra.run.dir={out}" in p.stderr
    assert len(read_jsonl(out / "results.jsonl")) < 6
    run_avos(*BOXES_ARGS, "runner.retry_errors=true", f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    assert len(read_jsonl(out / "results.jsonl")) == 6


def test_sample_keeps_the_difficulty_mix_and_is_seeded(boxes_tasks, tmp_path):
    import pytest

    from avos_core.errors import AvosError
    from avos_core.tasks import filter_tasks
    from avos_core.types import Pose, Task
    from avos_plugins.citysim.scenes import scene_info

    mix = ["easy"] * 55 + ["medium"] * 30 + ["hard"] * 15
    tasks = [Task(str(i), scene_info("1"), d, "", "a thing", (0.0, 0.0, 0.0), Pose(0, 0, 0, 0, 0))
             for i, d in enumerate(mix)]
    a = filter_tasks(tasks, sample=20, sample_seed=3)
    assert [t.difficulty for t in a].count("easy") == 11 and [t.difficulty for t in a].count("hard") == 3
    assert [int(t.id) for t in a] == sorted(int(t.id) for t in a)  # original order kept
    assert a == filter_tasks(tasks, sample=20, sample_seed=3)
    assert a != filter_tasks(tasks, sample=20, sample_seed=4)
    assert len(filter_tasks(tasks, sample=7, difficulty=["hard"])) == 7
    with pytest.raises(AvosError, match="dataset.sample"):
        filter_tasks(tasks, sample=101)
    # through the command line, before the limit
    out = tmp_path / "run"
    run_avos(*BOXES_ARGS, "dataset.sample=4", "dataset.limit=3", f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    assert len(read_jsonl(out / "results.jsonl")) == 3
    p = run_avos(*BOXES_ARGS, "dataset.sample=99", f"hydra.run.dir={tmp_path / 'bad'}", tasks=boxes_tasks)
    assert p.returncode != 0 and "dataset.sample" in p.stderr


def test_mid_episode_errors_count_as_failures_and_keep_what_was_done(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    p = run_avos(*BOXES_ARGS, "simulator.fail_at_step=3", f"hydra.run.dir={out}", tasks=boxes_tasks)
    assert p.returncode == 4, p.stderr
    recs = {r["task_id"]: r for r in read_jsonl(out / "results.jsonl")}
    bad = [r for r in recs.values() if r["error"]]
    assert sorted(r["task_id"] for r in bad) == ["2", "4", "6"]
    for r in bad:  # what it did before the error is kept
        assert "boom at step 3" in r["error"] and r["outcome"] == "error" and not r["success"]
        assert r["steps"] == 3 and len(r["trace"]) == 2 and r["wall_time_s"] > 0
        assert 0 < r["reset_time_s"] < r["wall_time_s"]  # the reset is part of the episode's time, not all of it
        assert r["final_distance"] is not None and r["nearest_distance"] is not None
    m = json.loads((out / "metrics.json").read_text())
    total = m["groups"]["total"]
    assert m["n_errors"] == 3 and total["n"] == 6  # the errored half is in the denominator
    ok = sum(r["success"] for r in recs.values())
    assert total["SR"] == pytest.approx(100.0 * ok / 6)


def test_outcome_fields_follow_the_ground_truth(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    run_avos(*BOXES_ARGS, f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    for r in read_jsonl(out / "results.jsonl"):
        dists = [t["distance"] for t in r["trace"]]
        assert r["nearest_distance"] <= min(dists) + 1e-9
        seen = [t["t"] for t in r["trace"] if t["target_in_view"]]
        assert r["first_seen_step"] == 0 or r["first_seen_step"] == (seen[0] if seen else None)  # 0: at the start
        if r["success"]:
            assert r["outcome"] == "success"
        elif r["stopped"]:
            assert r["outcome"] == "false_stop"
        elif r["first_within_step"] is None:
            assert r["outcome"] == "never_near"
        else:
            assert r["outcome"] in ("seen_not_stopped", "near_not_seen")


def test_a_run_dir_refused_at_start_stays_fresh_and_defaults_do_not_change_the_fingerprint(boxes_tasks, tmp_path):
    out = tmp_path / "run"
    p = run_avos(*BOXES_ARGS, "runner.max_fallback_share=2", f"hydra.run.dir={out}", tasks=boxes_tasks)
    assert p.returncode == 2 and "max_fallback_share" in p.stderr
    assert not (out / "results.jsonl").exists()
    run_avos(*BOXES_ARGS, "dataset.limit=2", f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    # the default, said out loud, is the same config
    run_avos(*BOXES_ARGS, "dataset.limit=3", "runner.success_radius=20.0", "runner.max_fallback_share=0.5",
             f"hydra.run.dir={out}", tasks=boxes_tasks, check=True)
    assert len(read_jsonl(out / "results.jsonl")) == 3
    p = run_avos(*BOXES_ARGS, "runner.success_radius=25", f"hydra.run.dir={out}", tasks=boxes_tasks)
    assert p.returncode == 2 and "runner.success_radius: 20.0 != 25.0" in p.stderr, p.stderr
