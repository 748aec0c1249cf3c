"""`avos simulator=airsim` end to end against the loopback AirSim double, with the server killed mid-run."""
import json
import socket
import threading

import pytest

from airsim_server import FakeAirSim, task_world, write_published_tasks
from conftest import read_jsonl, run_avos


def airsim_args(port: int, tasks_dir, out, *extra: str) -> list[str]:
    return ["simulator=airsim", "dataset=boxes_tasks", "agent=random_walk", "~llm", "~segmenter", "runner.progress=false",
            f"simulator.port={port}", "simulator.settle_s=0", "simulator.reconnect_backoff_s=0.2",
            f"simulator.target_objects_file={tasks_dir / 'objects.json'}", f"hydra.run.dir={out}", *extra]


@pytest.fixture
def published(tmp_path):
    return write_published_tasks(tmp_path / "tasks")


def test_episodes_run_through_the_cli(published, tmp_path):
    out = tmp_path / "run"
    with FakeAirSim(world=task_world) as srv:
        run_avos(*airsim_args(srv.port, published.parent, out), tasks=published, check=True)
        poses = [p for m, p in srv.calls if m == "simSetVehiclePose"]
    recs = read_jsonl(out / "results.jsonl")
    assert [r["task_id"] for r in recs] == ["1", "2", "3"] and not any(r["error"] for r in recs)
    assert all(1 <= r["steps"] <= 8 for r in recs)  # the scene record's step_all
    # the first teleport is the task file's start, in the task file's numbers
    assert poses[0][0]["position"] == {"x_val": 0.0, "y_val": -20.0, "z_val": -5.0}
    # every traced pose lies inside the scene record (read in its flipped frame, in ENU)
    for r in recs:
        for step in r["trace"]:
            x, y, z = step["pose"][:3]
            assert -40 <= x <= -10 and -40 <= y <= 60 and 1 <= z <= 30
    assert json.loads((out / "metrics.json").read_text())["n_errors"] == 0


def test_server_killed_mid_episode_and_restarted(published, tmp_path):
    out = tmp_path / "run"
    with FakeAirSim(world=task_world) as srv:
        seen = {"images": 0}
        lock = threading.Lock()

        def kill_once(method, params):
            with lock:
                if method == "simGetImages":
                    seen["images"] += 1
                    if seen["images"] == 4:  # in the first episode, after a few steps
                        srv.stop()
                        srv.restart_later(1.0)

        srv.on_call = kill_once
        p = run_avos(*airsim_args(srv.port, published.parent, out, "simulator.reconnect_attempts=5"), tasks=published,
                     check=True)
        assert srv.restarts == 1
    recs = read_jsonl(out / "results.jsonl")
    assert [r["task_id"] for r in recs] == ["1", "2", "3"] and not any(r["error"] for r in recs), recs
    assert "reconnecting" in p.stdout + p.stderr and "restoring the episode (UAV pose, target segmentation id)" in p.stdout + p.stderr


def test_server_gone_records_errors_then_retry_errors_reruns_them(published, tmp_path):
    out = tmp_path / "run"
    srv = FakeAirSim(world=task_world).start()
    port = srv.port

    def kill(method, params):
        if method == "simGetImages" and sum(m == "simGetImages" for m, _ in srv.calls) == 3:
            srv.stop()

    srv.on_call = kill
    args = airsim_args(port, published.parent, out, "simulator.reconnect_attempts=1", "simulator.reconnect_backoff_s=0.05")
    p = run_avos(*args, tasks=published)
    assert p.returncode == 4, p.stderr  # every task ran, all errored
    recs = read_jsonl(out / "results.jsonl")
    assert [r["task_id"] for r in recs] == ["1", "2", "3"]
    assert all("gave up after 1 reconnect attempt(s)" in r["error"] and "\n" not in r["error"] for r in recs), recs
    # the simulator is back: a resume with retry_errors runs exactly the failed episodes again
    srv.on_call = None
    srv.start(fresh=True)
    try:
        run_avos(*args, "runner.retry_errors=true", tasks=published, check=True)
    finally:
        srv.stop()
    recs = read_jsonl(out / "results.jsonl")
    assert sorted(r["task_id"] for r in recs) == ["1", "2", "3"] and not any(r["error"] for r in recs)


def test_unreachable_simulator_fails_before_the_run_on_one_line(published, tmp_path):
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    p = run_avos(*airsim_args(port, published.parent, tmp_path / "run"), tasks=published)
    err = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode != 0 and len(err) == 1, p.stderr
    assert err[0].startswith("avos: error: simulator 'airsim' cannot run task 1: cannot reach AirSim at "
                             f"127.0.0.1:{port}"), err[0]


def test_a_ground_truth_segmenter_on_airsim_is_refused_at_start(published, tmp_path):
    out = tmp_path / "run"
    # port 1: nothing listens there, and the refusal comes before any connection
    args = [a for a in airsim_args(1, published.parent, out) if a not in ("agent=random_walk", "~llm", "~segmenter")]
    p = run_avos(*args, "agent=prpsearcher", "llm=offline", "segmenter=gt", tasks=published)
    err = [ln for ln in p.stderr.strip().splitlines() if ln.startswith("avos: error")]
    assert p.returncode == 2 and len(err) == 1, p.stderr
    assert "segmenter 'gt'" in err[0] and "simulator 'airsim'" in err[0] and "grounded_sam" in err[0], err
    assert not (out / "results.jsonl").exists() and not (out / "run.json").exists()
