"""`runner.backend=ray`: the same records as the local pool, the driver the only writer, a killed
Ray worker's episode run again elsewhere (neither lost nor recorded twice), a killed driver
resumed from the run dir, and one-line failures (unknown backend, bad options, Ray missing, an
address where nothing answers). One local Ray serves the whole module (it is kept between runs
of a process, as a sweep's members share it)."""
import io
import json
import os
import signal
import socket
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from rich.console import Console

from conftest import BOXES_ARGS, ROOT, avos_cmd, read_jsonl, run_avos

pytest.importorskip("ray")

from avos_core import plugins, runner  # noqa: E402
from avos_core.cli import CONF_DIR  # noqa: E402
from avos_core.errors import AvosError  # noqa: E402

import avos_testkit  # noqa: E402

# tests/support/repro_runs.py's small citysim runs (8 tasks of citysim_mini, 12 steps, 160x120)
CITY = ["dataset=citysim_mini", "++dataset.limit=8", "++runner.progress=false", "++runner.step_limit=12",
        "++simulator.width=160", "++simulator.height=120"]
AGENTS = ["prpsearcher"]  # the paper's method (LLM, segmenter, maps); all 12 agent configs: bench/bench_ray.py --same
RAY = ["++runner.backend=ray", "++runner.workers=2"]
TIMING = ("wall_time_s", "reset_time_s")


@pytest.fixture(scope="module", autouse=True)
def testkit():
    plugins.load_plugins()
    if "testkit" not in {i.name for i in plugins.plugins()}:
        plugins.register_plugin(avos_testkit, "testkit")  # by hand: Ray workers must get it too
    yield
    import ray

    ray.shutdown()


def cfg_of(*overrides: str):
    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        return compose("config", overrides=list(overrides))


def run(out: Path, *overrides: str) -> str:
    """Run in this process; returns what the runner printed."""
    buf = io.StringIO()
    runner.run(cfg_of(*overrides), out, console=Console(file=buf, width=200))
    return buf.getvalue()


def lines(run_dir: Path) -> list[str]:
    """results.jsonl without its timing fields, one canonical line per task, in task order."""
    recs = read_jsonl(run_dir / "results.jsonl")
    for r in recs:
        for k in TIMING:
            r.pop(k, None)
    return sorted(json.dumps(r, sort_keys=True) for r in recs)


def boxes(tasks: Path, monkeypatch, *extra: str) -> list[str]:
    monkeypatch.setenv("AVOS_TEST_TASKS", str(tasks))
    return [*BOXES_ARGS, *extra]


def closed_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_unknown_backend_fails_on_one_line_before_the_run_dir(tmp_path):
    with pytest.raises(AvosError) as e:
        run(tmp_path / "run", *CITY, "++runner.backend=dask")
    assert str(e.value) == "invalid config runner.backend='dask'; valid: local, ray"
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("over, text", [
    ("++runner.ray.num_cpus=0", "invalid config runner.ray.num_cpus=0.0; valid: > 0"),
    ("++runner.ray.adress=auto", "invalid config runner.ray.adress: Key 'adress' not in 'RayConfig' (valid keys: address,"),
    ("++runner.ray.address=nowhere", "invalid config runner.ray.address='nowhere'; valid: empty, auto, host:port or ray://host:port"),
])
def test_bad_ray_options_fail_on_one_line(tmp_path, over, text):
    with pytest.raises(AvosError) as e:
        run(tmp_path / "run", *CITY, *RAY, over)
    assert str(e.value).startswith(text) and "\n" not in str(e.value)
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("scheme", ["", "ray://"])
def test_an_address_where_nothing_answers_fails_on_one_line_in_bounded_time(tmp_path, scheme):
    address = f"{scheme}127.0.0.1:{closed_port()}"
    t0 = time.monotonic()
    with pytest.raises(AvosError) as e:
        run(tmp_path / "run", *CITY, *RAY, f"++runner.ray.address={address}", "++runner.ray.connect_timeout_s=3")
    assert time.monotonic() - t0 < 3 + 5  # the probe's timeout and the config's checks, never Ray's minutes of retries
    msg = str(e.value)
    assert msg.startswith(f"runner.ray.address={address}: no Ray cluster answers there (") and "\n" not in msg
    assert not (tmp_path / "run").exists()


def test_without_ray_installed_the_cli_names_the_extra(boxes_tasks, tmp_path):
    fake = tmp_path / "noray" / "ray"
    fake.mkdir(parents=True)
    (fake / "__init__.py").write_text("raise ImportError(\"No module named 'ray'\")\n")
    p = run_avos(*BOXES_ARGS, "runner.backend=ray", f"hydra.run.dir={tmp_path / 'run'}", tasks=boxes_tasks,
                 env={"PYTHONPATH": str(fake.parent)})
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and err[-1] == ("avos: error: runner.backend=ray needs Ray, which is not installed "
                                             "(No module named 'ray'); install it with pip install 'avos[ray]'"), p.stderr
    assert not (tmp_path / "run" / "results.jsonl").exists()


@pytest.mark.parametrize("agent", AGENTS)
def test_ray_gives_the_records_of_the_local_run(tmp_path_factory, agent):
    root = tmp_path_factory.mktemp(f"same_{agent}")
    run(root / "local", f"agent={agent}", *CITY)
    run(root / "ray", f"agent={agent}", *CITY, *RAY)
    ref, other = lines(root / "local"), lines(root / "ray")
    assert len(ref) == 8 and not any(json.loads(x)["error"] for x in ref)
    assert other == ref, f"{agent}: {sum(a != b for a, b in zip(ref, other))} task(s) differ between local and ray"


def _descends(pid: str, ancestor: int) -> bool:
    for _ in range(10):
        pid = (Path("/proc") / pid / "stat").read_text().rsplit(")", 1)[1].split()[1]
        if pid == str(ancestor):
            return True
        if pid in ("0", "1"):
            return False
    return False


def ray_processes(driver: int) -> dict[int, str]:
    """pid -> title of the Ray processes a driver started (the raylet it starts forks the workers)."""
    out = {}
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and _descends(d.name, driver):
                out[int(d.name)] = (d / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
        except OSError:
            continue
    return out


def test_a_killed_ray_worker_and_a_killed_driver_lose_and_duplicate_nothing(boxes_tasks, tmp_path, monkeypatch):
    """Kill a busy Ray worker (its episode runs again on a new worker), then the driver (the run
    resumes from the run dir): every task recorded once, each record the one a local run gives."""
    run(tmp_path / "local", *boxes(boxes_tasks, monkeypatch))
    out = tmp_path / "run"
    args = [*BOXES_ARGS, "simulator.delay_s=0.15", "runner.backend=ray", "runner.workers=2", f"hydra.run.dir={out}"]
    env = dict(os.environ, AVOS_TEST_TASKS=str(boxes_tasks))
    env.pop("AVOS_LOAD_PLUGINS", None)
    log = tmp_path / "driver.log"
    with open(log, "w") as f:
        driver = subprocess.Popen(avos_cmd(*args), cwd=ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)

    def recorded() -> int:
        return len(read_jsonl(out / "results.jsonl")) if (out / "results.jsonl").exists() else 0

    killed, deadline = None, time.monotonic() + 120
    while killed is None and driver.poll() is None and time.monotonic() < deadline:
        busy = [p for p, title in ray_processes(driver.pid).items() if title.startswith("ray::_EpisodeWorker.run")]
        if busy and recorded() >= 1:
            killed = busy[0]
            os.kill(killed, signal.SIGKILL)  # mid-episode: Ray titles a worker by the method it is in
        time.sleep(0.05)
    assert killed is not None, "no busy Ray worker was found to kill"
    while recorded() < 3 and driver.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    its_ray = ray_processes(driver.pid)
    driver.kill()
    driver.wait()
    before = read_jsonl(out / "results.jsonl")
    assert 3 <= len(before) < 6, "the driver should die mid-run"
    said = log.read_text()
    assert f"ray worker (pid {killed}) died" in said and "re-running task(s)" in said, said
    # the Ray it started dies with it; Ray's agents wait for a GCS that is gone and exit a minute or so later
    core = [p for p, title in its_ray.items() if "Agent" not in title]
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in core):
        time.sleep(0.2)
    left = [p for p in core if Path(f"/proc/{p}").exists()]
    for p in its_ray:
        if Path(f"/proc/{p}").exists():
            os.kill(p, signal.SIGKILL)
    assert core and not left, f"Ray processes of the killed driver outlived it: {[its_ray[p] for p in left]}"
    run(out, *boxes(boxes_tasks, monkeypatch, "++simulator.delay_s=0.15", *RAY))  # resumed, on this process's Ray
    after = read_jsonl(out / "results.jsonl")
    ids = [r["task_id"] for r in after]
    assert sorted(ids) == [str(i) for i in range(1, 7)] and after[: len(before)] == before, "each task exactly once"
    assert lines(out) == lines(tmp_path / "local"), "an episode run again gives the record it would have given"


def test_a_worker_that_cannot_start_fails_the_run_on_one_line(boxes_tasks, tmp_path, monkeypatch):
    """A plugin the driver has and the workers cannot import (a package missing on a node)."""
    mod = types.ModuleType("avos_driver_only_plugin")  # importable in no other process
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    plugins.register_plugin(mod, "driver_only")
    try:
        with pytest.raises(AvosError) as e:
            run(tmp_path / "run", *boxes(boxes_tasks, monkeypatch, *RAY))
    finally:
        plugins.unregister_plugin("driver_only")
    msg = str(e.value)
    assert msg.startswith("a Ray worker could not start: ") and "avos_driver_only_plugin" in msg and "\n" not in msg, msg
    assert not (tmp_path / "run" / "results.jsonl").exists()


def test_max_episode_errors_and_retry_errors_keep_their_rules_on_ray(boxes_tasks, tmp_path, monkeypatch):
    out = tmp_path / "run"
    said = run(out, *boxes(boxes_tasks, monkeypatch, "++simulator.fail_on_task=1", "++simulator.delay_s=0.05",
                           "++runner.max_episode_errors=1", *RAY))
    first = read_jsonl(out / "results.jsonl")
    assert [r["task_id"] for r in first if r["error"]] == ["1"] and len(first) < 6, said
    assert "run stopped early" in said
    run(out, *boxes(boxes_tasks, monkeypatch, "++runner.retry_errors=true", *RAY))
    ids = [r["task_id"] for r in read_jsonl(out / "results.jsonl")]
    assert sorted(ids) == [str(i) for i in range(1, 7)] and not any(r["error"] for r in read_jsonl(out / "results.jsonl"))
