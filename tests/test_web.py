"""plugins/web over HTTP (no browser): the human agent flown through the page's API by a scripted
person, what the page may see, bad requests, resume, replay re-rendering and path confinement,
and the main table's Human row. The browser itself: tests/test_web_browser.py."""
from __future__ import annotations

import json
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from avos_core import plugins, runner
from avos_core.cli import _compose
from avos_core.config import InvalidConfig, build, validate
from avos_plugins.web import human
from avos_plugins.web.server import Server, create_app

FLY = ["agent=human", "dataset=citysim_mini", "runner.step_limit=4", "~llm", "~segmenter", "runner.progress=false",
       "+agent.planner.port=0", "+agent.planner.linger_s=0"]
# evaluator-side words: none may appear in what the page gets while an episode runs
GROUND_TRUTH_KEYS = {"target_position", "distance", "final_distance", "nearest_distance", "outcome", "success",
                     "target_in_view", "target_visible_at_end", "target_id", "instance", "semantic", "classes",
                     "labels", "extras", "optimal_path_length", "target_image_path"}


@contextmanager
def flying(run_dir: Path, *extra: str):
    """The runner with agent=human in a thread; yields (hub, a client for its server, the run's result)."""
    cfg = _compose([*FLY, f"+agent.planner.run_dir={run_dir}", *extra])
    result: dict = {}
    t = threading.Thread(target=lambda: result.update(runner.run(cfg, run_dir)), daemon=True)
    t.start()
    deadline = time.monotonic() + 60
    while not human._HUBS and time.monotonic() < deadline:
        time.sleep(0.05)
    hub = next(iter(human._HUBS.values()))
    client = httpx.Client(base_url=f"http://127.0.0.1:{hub.port}", timeout=60)
    try:
        yield hub, client, result, t
    finally:
        t.join(60)
        client.close()
        hub.stop()


def wait_state(client: httpx.Client, want: str, timeout: float = 60) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        s = client.get("/api/fly/state").json()
        if s["state"] == want:
            return s
        time.sleep(0.1)
    raise AssertionError(f"the page never reached state {want!r} (last: {s})")


def keys_of(x) -> set[str]:
    if isinstance(x, dict):
        return set(x) | {k for v in x.values() for k in keys_of(v)}
    if isinstance(x, list):
        return {k for v in x for k in keys_of(v)}
    return set()


def assert_no_ground_truth(text: str, target: tuple) -> None:
    data = json.loads(text)
    leaked = keys_of(data) & GROUND_TRUTH_KEYS
    assert not leaked, f"the page got ground truth during an episode: {leaked}"
    for v in target:  # the target's coordinates, however they might be rounded
        for fmt in ("{:.1f}", "{:.2f}", "{:.3f}"):
            assert fmt.format(v) not in text.replace(" ", ""), f"a target coordinate ({v}) reached the page"


PLAN = {"1": ["Go Forward", "Turn Left", "Go Up", "Stop"], "2": ["Go Forward", "Go Right", "Go Up", "Go Down"]}


@pytest.fixture(scope="module")
def flown(tmp_path_factory):
    """Two citysim tasks flown through the API: what the page saw, and the run dir."""
    plugins.load_plugins()
    run_dir = tmp_path_factory.mktemp("outputs") / "runs" / "human1"
    tasks = {t.id: t for t in build("dataset", _compose(["dataset=citysim_mini"]).dataset, "dataset").load()}
    seen: dict = {"views": {}, "refused": [], "bad": {}}
    with flying(run_dir, "+dataset.limit=2") as (hub, c, result, thread):
        for task_id, actions in PLAN.items():
            s = wait_state(c, "flying")
            assert s["task"] == task_id and s["limit"] == 4 and s["step"] == 0
            target = tasks[task_id].target_position
            views = seen["views"].setdefault(task_id, [])
            for a in actions:
                r = c.get("/api/fly/state")
                assert_no_ground_truth(r.text, target)
                views.append(c.get(f"/api/fly/view?episode={s['episode']}").content)
                if task_id == "1" and a == "Turn Left":
                    seen["bad"] = bad_requests(c, s, hub)
                if task_id == "2" and a == "Go Up":
                    seen["live replay"] = {t: c.get("/api/episode", params={"path": ".", "task": t}) for t in ("1", "2")}
                r = c.post("/api/fly/act", json={"episode": s["episode"], "step": s["step"], "action": a})
                assert r.status_code == 200, r.text
                s = r.json()
                if s["state"] == "flying":
                    assert_no_ground_truth(r.text, target)
                    seen["refused"].append(s["message"])
            over = wait_state(c, "over")
            seen.setdefault("outcomes", {})[task_id] = over["outcome"]
            assert c.post("/api/fly/next").json()["state"] in ("flying", "waiting")
        thread.join(60)
    seen["result"] = result
    return run_dir, seen, tasks


def bad_requests(c: httpx.Client, s: dict, hub) -> dict:
    """Refused requests mid-episode; none may change the episode."""
    ep, step = s["episode"], s["step"]
    out = {
        "unknown action": c.post("/api/fly/act", json={"episode": ep, "step": step, "action": "Barrel Roll"}),
        "stale step": c.post("/api/fly/act", json={"episode": ep, "step": step - 1, "action": "Go Up"}),
        "stale episode": c.post("/api/fly/act", json={"episode": ep + 5, "step": step, "action": "Go Up"}),
        "malformed": c.post("/api/fly/act", content=b"{not json", headers={"Content-Type": "application/json"}),
        "not an object": c.post("/api/fly/act", json=["Go Up"]),
        "unknown field": c.post("/api/fly/act", json={"episode": ep, "step": step, "action": "Go Up", "x": 1}),
        "no session": httpx.post(f"http://127.0.0.1:{hub.port}/api/fly/act", json={"episode": ep, "step": step, "action": "Go Up"}),
        "no session view": httpx.get(f"http://127.0.0.1:{hub.port}/api/fly/view?episode={ep}"),
        "bad query": c.get("/api/fly/view?episode=one"),
    }
    # another person (no cookie) waits: the episode is taken; the same browser (its cookie) continues it
    out["other page"] = httpx.get(f"http://127.0.0.1:{hub.port}/api/fly/state").json()
    again = httpx.Client(base_url=f"http://127.0.0.1:{hub.port}", cookies=c.cookies)
    out["reopened"] = again.get("/api/fly/state").json()
    again.close()
    out["after"] = c.get("/api/fly/state").json()
    return out


def test_a_person_flies_through_the_page_and_the_runner_records_it(flown):
    run_dir, seen, _ = flown
    recs = [json.loads(x) for x in (run_dir / "results.jsonl").read_text().splitlines()]
    assert [r["task_id"] for r in recs] == ["1", "2"]
    for r in recs:
        assert r["agent"] == "human" and not r["error"] and not r["privileged_perception"]
        assert [t["action"] for t in r["trace"]] == PLAN[r["task_id"]]  # the person's actions, nothing else
    assert recs[0]["stopped"] and recs[0]["steps"] == 4
    assert not recs[1]["stopped"] and recs[1]["steps"] == 4  # the step limit ended it
    assert seen["result"]["n_episodes"] == 2 and (run_dir / "metrics.json").is_file()
    # the outcome shown after the episode is the evaluator's record
    for r in recs:
        assert seen["outcomes"][r["task_id"]] == {k: r[k] for k in seen["outcomes"][r["task_id"]]}
    view = cv2.imdecode(np.frombuffer(seen["views"]["1"][0], np.uint8), cv2.IMREAD_COLOR)
    assert view.shape == (480, 640, 3) and view.std() > 5


def test_a_refused_move_says_why_from_the_uavs_own_pose(flown):
    run_dir, seen, _ = flown
    recs = {json.loads(x)["task_id"]: json.loads(x) for x in (run_dir / "results.jsonl").read_text().splitlines()}
    said = [m for m in seen["refused"] if m]
    truth = [(r["task_id"], t["action"], t["refused"]) for r in recs.values() for t in r["trace"] if t["refused"]]
    assert said and len(said) == len(truth), (said, truth)
    for msg, (_, action, why) in zip(said, truth):
        assert msg.startswith(f"{action} refused: ") and why.replace("_", " ") in msg
    assert sum(r["counters"]["refused_moves"] for r in recs.values()) == len(truth)


def test_the_fly_server_replays_only_finished_episodes_of_its_run(flown):
    _, seen, tasks = flown
    done, flying_now = seen["live replay"]["1"], seen["live replay"]["2"]
    assert done.status_code == 200 and done.json()["task"]["target"] == list(tasks["1"].target_position)
    assert flying_now.status_code == 404 and flying_now.json()["error"] == "no episode of task '2' in this run"


def test_bad_requests_get_a_one_line_4xx_and_change_nothing(flown):
    _, seen, _ = flown
    b = seen["bad"]
    expect = {"unknown action": (400, "unknown action 'Barrel Roll'; valid: Go Up, Go Down"),
              "stale step": (409, "stale request: the episode is at step 1, not 0"),
              "stale episode": (409, "stale request: episode 6"),
              "malformed": (400, "malformed request"), "not an object": (400, "malformed request"),
              "unknown field": (400, "unknown field(s) x"), "no session": (409, "stale session"),
              "no session view": (409, "stale session"), "bad query": (400, "bad request: episode")}
    for name, (code, text) in expect.items():
        r = b[name]
        assert r.status_code == code, (name, r.status_code, r.text)
        msg = r.json()["error"]
        assert text in msg and "\n" not in msg, (name, msg)
    assert b["other page"]["state"] == "waiting"
    assert b["reopened"]["state"] == "flying" and b["reopened"]["step"] == 1 and b["reopened"]["task"] == "1"
    assert b["after"]["step"] == 1  # nothing above moved the episode on


def test_a_stopped_run_resumes_with_the_next_unfinished_task(flown, tmp_path):
    src, _, _ = flown
    run_dir = tmp_path / "resumed"
    run_dir.mkdir()
    for name in ("results.jsonl", "run.json"):
        (run_dir / name).write_text((src / name).read_text())
    with flying(run_dir, "+dataset.limit=3") as (hub, c, result, thread):
        s = wait_state(c, "flying")
        assert s["task"] == "3"  # tasks 1 and 2 are done
        c.post("/api/fly/act", json={"episode": s["episode"], "step": 0, "action": "Stop"})
        wait_state(c, "over")
        thread.join(60)
    recs = [json.loads(x) for x in (run_dir / "results.jsonl").read_text().splitlines()]
    assert [r["task_id"] for r in recs] == ["1", "2", "3"] and result["n_episodes"] == 3


def test_replay_re_renders_what_the_person_saw(flown):
    run_dir, seen, tasks = flown
    c = TestClient(create_app(None, [run_dir.parent.parent]))
    runs = c.get("/api/runs").json()["runs"]
    assert [(r["path"], r["agent"], r["n"]) for r in runs] == [("runs/human1", "human", 2)]
    run = c.get("/api/run", params={"path": "runs/human1"}).json()
    assert [e["task_id"] for e in run["episodes"]] == ["1", "2"] and run["metrics"]["n_episodes"] == 2
    ep = c.get("/api/episode", params={"path": "runs/human1", "task": "1"}).json()
    assert ep["render"] == {"ok": True, "why": ""}
    assert ep["task"]["target"] == list(tasks["1"].target_position)  # revealed in replay
    frames = [c.get("/api/frame", params={"path": "runs/human1", "task": "1", "t": k}).content for k in range(4)]
    assert frames == seen["views"]["1"]  # the same simulator flown again: the very frames the person saw
    assert len(set(frames)) > 1
    r = c.get("/api/frame", params={"path": "runs/human1", "task": "1", "t": 9})
    assert r.status_code == 400 and r.json()["error"] == "step 9 is outside the episode: valid 0..4"
    assert c.get("/api/target_image", params={"path": "runs/human1", "task": "1"}).content[:4] == b"\x89PNG"


def test_replay_paths_stay_inside_the_outputs_root(tmp_path):
    root, outside = tmp_path / "outputs", tmp_path / "secret"
    for d in (root / "runs" / "a", outside):
        d.mkdir(parents=True)
        (d / "results.jsonl").write_text(json.dumps({"task_id": "1", "agent": "re", "trace": []}) + "\n")
    (root / "runs" / "link").symlink_to(outside)
    c = TestClient(create_app(None, [root]))
    assert c.get("/api/run", params={"path": "runs/a"}).status_code == 200
    refused = {"../secret": 400, "runs/../../secret": 400, str(outside): 400, "/etc": 400, "runs/link": 403,
               "runs/nothing": 404, "": 400}
    for path, code in refused.items():
        for url, extra in (("/api/run", {}), ("/api/episode", {"task": "1"}), ("/api/frame", {"task": "1", "t": 0}),
                           ("/api/sweep", {})):
            r = c.get(url, params={"path": path, **extra})
            assert r.status_code == (404 if url == "/api/sweep" and code == 200 else code), (url, path, r.text)
            assert "\n" not in r.json()["error"]
    assert c.get("/api/run", params={"path": "runs/a", "root": 3}).status_code == 404
    assert [r["path"] for r in c.get("/api/runs").json()["runs"]] == ["runs/a"]  # the symlink is not followed
    assert c.get("/api/fly/state").status_code == 404  # a replay server has no fly API


def test_an_airsim_run_is_replayed_without_frames_and_says_why(tmp_path):
    d = tmp_path / "outputs" / "airsim_run"
    d.mkdir(parents=True)
    cfg = _compose(["dataset=citysim_mini", "simulator=airsim"])
    from omegaconf import OmegaConf

    (d / ".hydra").mkdir()
    (d / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    (d / "results.jsonl").write_text(json.dumps({"task_id": "1", "agent": "re", "trace": [
        {"t": 1, "action": "Go Up", "pose": [0, 0, 9, 0, 0], "distance": 40.0}]}) + "\n")
    c = TestClient(create_app(None, [tmp_path / "outputs"]))
    ep = c.get("/api/episode", params={"path": "airsim_run", "task": "1"}).json()
    assert not ep["render"]["ok"] and "cannot be re-rendered: simulator 'airsim'" in ep["render"]["why"]
    r = c.get("/api/frame", params={"path": "airsim_run", "task": "1", "t": 1})
    assert r.status_code == 404 and "cannot be re-rendered" in r.json()["error"]


def test_the_human_agent_refuses_what_would_take_the_page_away():
    plugins.load_plugins()
    for override, field in (("runner.workers=2", "workers"), ("runner.backend=ray", "backend"), ("+agent.planner.port=70000", "port")):
        cfg = _compose(["agent=human", override])
        with pytest.raises(InvalidConfig, match=rf"^invalid config agent.planner.{field}="):
            validate("planner", cfg.agent.planner, "agent.planner")


def test_a_host_other_than_loopback_is_warned_about(capfd):
    s = Server(create_app(None, []), "0.0.0.0", 0)
    try:
        assert httpx.get(f"http://127.0.0.1:{s.port}/api/runs").json()["runs"] == []
    finally:
        s.stop()
    assert "warning: serving on 0.0.0.0" in capfd.readouterr().err
    s = Server(create_app(None, []), "127.0.0.1", 0)
    s.stop()
    assert "warning" not in capfd.readouterr().err


def test_the_main_tables_human_row_comes_from_human_runs(flown, tmp_path, monkeypatch):
    from avos_plugins.baselines import table

    human_dir, _, _ = flown
    monkeypatch.chdir(tmp_path)
    sweep = tmp_path / "outputs" / "multirun" / "s"
    member = sweep / "0_agent=re"
    member.mkdir(parents=True)
    (member / "run.json").write_text((human_dir / "run.json").read_text())  # the same dataset
    metrics = json.loads((human_dir / "metrics.json").read_text()) | {"agent": "re"}
    runs = [{"label": "agent=re", "dir": str(member), "overrides": ["agent=re"], "error": None, "metrics": metrics}]
    table.write(sweep, runs)
    assert "| Human (not run) |" in (sweep / "main_table.md").read_text() and table.HUMAN_NOTE in (sweep / "main_table.md").read_text()
    flights = tmp_path / "outputs" / "runs" / "h"
    flights.mkdir(parents=True)
    for name in ("results.jsonl", "run.json"):
        (flights / name).write_text((human_dir / name).read_text())
    table.write(sweep, runs)
    md = (sweep / "main_table.md").read_text()
    row = next(ln for ln in md.splitlines() if ln.startswith("| Human |"))
    ours = json.loads((human_dir / "metrics.json").read_text())["groups"]["total"]
    assert "Human: 2 tasks flown by people in 1 agent=human run(s)" in md
    assert f"{ours['SR']:.1f} [{ours['SR_ci'][0]:.1f}, {ours['SR_ci'][1]:.1f}]" in row.replace("  ", " ")
    other = json.loads((human_dir / "run.json").read_text())
    other["config"]["dataset"]["size"] = 605  # another dataset's human runs do not count
    (flights / "run.json").write_text(json.dumps(other))
    table.write(sweep, runs)
    assert "| Human (not run) |" in (sweep / "main_table.md").read_text()


def test_the_human_agent_reaches_no_simulator_task_or_segmenter(flown, tmp_path):
    """Not even once the page's replay holds a simulator and the tasks of the run."""
    from test_ground_truth_channel import _reachable

    from avos_core.interfaces import Segmenter, Simulator
    from avos_core.runner import Worker
    from avos_core.types import Segmentation, Task

    run_dir, _, _ = flown
    plugins.load_plugins()
    w = Worker.create(_compose(["agent=human", "dataset=citysim_mini", "+agent.planner.port=0",
                                "+agent.planner.linger_s=0", f"+agent.planner.run_dir={run_dir}"]), tmp_path)
    try:
        _, agent = w.slots[0]
        assert w.cfg.segmenter.name == "gt" and w.llm is not None  # the default run has both
        assert agent.planner.segmenter is None and agent.planner.llm is None  # what feeds the page
        r = httpx.get(f"http://127.0.0.1:{agent.planner.hub.port}/api/frame", params={"path": ".", "task": "1", "t": 1})
        assert r.status_code == 200  # the replay now holds a simulator and the tasks
        held = {type(x).__name__ for x in _reachable(agent.planner) if isinstance(x, (Simulator, Task, Segmentation, Segmenter))}
        assert not held, f"the human planner can reach {sorted(held)}"
    finally:
        agent.planner.hub.stop()
        w.close()


def test_two_people_fly_at_once_on_separate_tasks(tmp_path):
    run_dir = tmp_path / "two"
    with flying(run_dir, "+dataset.limit=2", "runner.concurrency=2") as (hub, a, result, thread):
        b = httpx.Client(base_url=str(a.base_url), timeout=60)
        sa, sb = wait_state(a, "flying"), wait_state(b, "flying")
        assert sa["task"] != sb["task"] and {sa["task"], sb["task"]} == {"1", "2"}
        moves = {sa["task"]: ["Go Up", "Stop"], sb["task"]: ["Turn Left", "Turn Left", "Stop"]}
        for client, s in ((a, sa), (b, sb)):  # interleaved: each page acts only on its own episode
            r = client.post("/api/fly/act", json={"episode": s["episode"], "step": 0, "action": moves[s["task"]][0]})
            assert r.json()["task"] == s["task"] and r.json()["step"] == 1
        other = b.post("/api/fly/act", json={"episode": sa["episode"], "step": 1, "action": "Stop"})
        assert other.status_code == 409  # b cannot act on a's episode
        for client, s in ((a, sa), (b, sb)):
            for k, action in enumerate(moves[s["task"]][1:], start=1):
                client.post("/api/fly/act", json={"episode": s["episode"], "step": k, "action": action})
            wait_state(client, "over")
        thread.join(60)
        b.close()
    recs = {json.loads(x)["task_id"]: json.loads(x) for x in (run_dir / "results.jsonl").read_text().splitlines()}
    assert {t: [s["action"] for s in r["trace"]] for t, r in recs.items()} == moves


def test_a_sweep_lists_its_members_as_links(tmp_path):
    from avos_core import sweep

    root = tmp_path / "outputs"
    for i, agent in enumerate(("re", "fbe")):
        d = root / "multirun" / "s" / f"{i}_agent={agent}"
        (d / ".hydra").mkdir(parents=True)
        (d / ".hydra" / "overrides.yaml").write_text(f"- agent={agent}\n")
        rec = {"task_id": "1", "difficulty": "easy", "agent": agent, "success": i == 1, "steps": 3, "trace": []}
        (d / "results.jsonl").write_text(json.dumps(rec) + "\n")
        runner.write_metrics(d, [rec], agent)
    sweep.summarize(root / "multirun" / "s")
    c = TestClient(create_app(None, [root]))
    assert [s["path"] for s in c.get("/api/runs").json()["sweeps"]] == ["multirun/s"]
    w = c.get("/api/sweep", params={"path": "multirun/s"}).json()
    assert [(r["label"], r["path"], r["total"]["SR"]) for r in w["runs"]] == [
        ("agent=re", "multirun/s/0_agent=re", 0.0), ("agent=fbe", "multirun/s/1_agent=fbe", 100.0)]
    assert "summary.md" in w["tables"]
    ep = c.get("/api/episode", params={"path": "multirun/s/0_agent=re", "task": "1"}).json()
    assert ep["same_task"] == [{"root": 0, "path": "multirun/s/1_agent=fbe", "agent": "fbe"}]  # to show side by side


def test_a_planners_decision_info_reaches_the_trace(boxes_tasks):
    """What a planner says about a decision (PRPSearcher: its advice) is kept per step for the replay."""
    import avos_testkit

    from avos_core.builtins import NoPerceiver, NoReasoner
    from avos_core.config import RunnerConfig
    from avos_core.interfaces import Agent, NoConfig, Planner
    from avos_core.runner import run_episode
    from avos_core.tasks import load_task_file
    from avos_core.types import Action, Decision

    class Advised(Planner):
        name = "advised"

        def plan(self, obs, memory):
            return Decision(Action.TURN_LEFT, info={"source": "explore", "explore": "Turn Left", "step": memory.step})

    agent = Agent("advised", NoPerceiver(NoConfig()), NoReasoner(NoConfig()), Advised(NoConfig()))
    res = run_episode(load_task_file(boxes_tasks).tasks[0], avos_testkit.BoxesSim(avos_testkit.BoxesConfig()), agent,
                      RunnerConfig(step_limit=3))
    assert [t["info"] for t in res.trace] == [{"source": "explore", "explore": "Turn Left", "step": k} for k in range(3)]


def test_avos_web_serves_the_given_outputs_and_refuses_a_missing_one(tmp_path):
    import subprocess
    import sys

    exe = Path(sys.executable).parent / "avos-web"
    bad = subprocess.run([str(exe), "--outputs", str(tmp_path / "nope")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.strip() == f"avos-web: error: --outputs {tmp_path / 'nope'} is not a directory"
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "results.jsonl").write_text(json.dumps({"task_id": "1", "agent": "re", "trace": []}) + "\n")
    p = subprocess.Popen([str(exe), "--outputs", str(tmp_path), "--port", "0"], stderr=subprocess.PIPE, text=True)
    try:
        line = p.stderr.readline()
        assert line.startswith("avos web: replay at http://127.0.0.1:") and "warning" not in line
        url = line.split(" at ")[1].split()[0].replace("/replay", "")
        assert [r["path"] for r in httpx.get(url + "/api/runs").json()["runs"]] == ["r"]
        assert httpx.get(url + "/").headers["location"] == "/replay"  # no fly page without a run
        assert "avos: replay" in httpx.get(url + "/", follow_redirects=True).text
    finally:
        p.terminate()
        p.wait(10)
