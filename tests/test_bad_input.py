"""Bad input and faults that used to get through: non-finite and mistyped task fields, empty task
files and selections, unwritable run dirs, --cfg/--info with component fields, out-of-range
numbers on the command line, and a planning fallback that stopped the UAV."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import avos_testkit
from conftest import BOXES_ARGS, ROOT, run_avos
from test_core_errors import one_line_error

from avos_core import plugins
from avos_core.errors import AvosError
from avos_core.queries import Query
from avos_plugins.prpsearcher.queries import Advice, PlanningQuery
from avos_core.tasks import filter_tasks, load_task_file
from avos_plugins.cityavos.validate import validate_task_file
from avos_core.types import Action
from avos_plugins.cityavos import DATA_DIR

INF, NAN = float("inf"), float("nan")


def _set(key, i, v):
    def f(t):
        t[key][i] = v
    return f


BAD_TASKS = [  # (id, mutation of task 2, text the error must hold)
    ("inf_yaw", _set("initial_pos", 5, INF), "field initial_pos[5] (yaw) must be a finite number, got inf"),
    ("nan_yaw", _set("initial_pos", 5, NAN), "field initial_pos[5] (yaw) must be a finite number, got nan"),
    ("nan_target", _set("target_pos", 1, NAN), "field target_pos[1] (y) must be a finite number, got nan"),
    ("string_number", _set("initial_pos", 0, "6360"), "field initial_pos[0] (x) must be a finite number, got '6360'"),
    ("bool_number", _set("target_pos", 2, True), "field target_pos[2] (z) must be a finite number, got True"),
    ("int_text", lambda t: t.update(target_text=123), "field 'target_text' must be a non-empty string, got 123"),
    ("empty_text", lambda t: t.update(target_text=" "), "field 'target_text' must be a non-empty string"),
    ("int_grade", lambda t: t.update(mission_grade=2), "mission_grade 2 is not one of 1, 2, 3"),
    ("bad_opl", lambda t: t.update(optimal_path_length="far"), "field 'optimal_path_length' must be a finite number"),
]


def cityavos_dir(tmp_path: Path, mutate=None, tasks=None, name: str = "data") -> Path:
    """A cityavos data_dir whose 605 file is the published first three tasks, task 2 mutated."""
    if tasks is None:
        tasks = json.loads((DATA_DIR / "target_information_605.json").read_text())[:3]
        if mutate:
            mutate(tasks[1])
    d = tmp_path / name
    d.mkdir()
    (d / "target_information_605.json").write_text(json.dumps(tasks))
    shutil.copy(DATA_DIR / "scenes.json", d)
    return d


def dataset_validate(*args: str) -> subprocess.CompletedProcess:
    code = "import sys; from avos_plugins.citysim.benchmark.cli import main; main(sys.argv[1:])"
    return subprocess.run([sys.executable, "-c", code, "validate", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)


def dataset_error(p: subprocess.CompletedProcess) -> str:
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert p.stderr.startswith("avos-dataset: error: ")
    return p.stderr.strip()


@pytest.mark.parametrize("mutate, needle", [b[1:] for b in BAD_TASKS], ids=[b[0] for b in BAD_TASKS])
def test_bad_task_field_names_file_task_and_field(tmp_path, mutate, needle):
    path = cityavos_dir(tmp_path, mutate) / "target_information_605.json"
    for load in (load_task_file, validate_task_file):
        with pytest.raises(AvosError) as err:
            load(path)
        msg = str(err.value)
        assert str(path) in msg and "mission_id '2'" in msg and needle in msg, msg


def test_non_finite_scene_record(tmp_path):
    d = cityavos_dir(tmp_path)
    scenes = json.loads((d / "scenes.json").read_text())
    scenes[0]["x_max"] = INF
    (d / "scenes.json").write_text(json.dumps(scenes))
    with pytest.raises(AvosError, match=r"scenes file .*scenes.json: record 0: field\(s\) x_max must be finite"):
        load_task_file(d / "target_information_605.json")
    scenes[0]["x_max"], scenes[0]["step_x"] = 10.0, 0  # a zero step would never move the UAV
    (d / "scenes.json").write_text(json.dumps(scenes))
    with pytest.raises(AvosError, match=r"scenes file .*scenes.json: record 0: field\(s\) step_x must be > 0"):
        load_task_file(d / "target_information_605.json")


def test_empty_task_file(tmp_path):
    path = cityavos_dir(tmp_path, tasks=[]) / "target_information_605.json"
    with pytest.raises(AvosError, match="holds no tasks"):
        load_task_file(path)
    assert str(path) in dataset_error(dataset_validate(str(path)))


def test_zero_tasks_selected_names_the_filters(boxes_tasks):
    tasks = load_task_file(boxes_tasks).tasks
    with pytest.raises(AvosError, match=r"filters dataset.limit=0 select 0 of the dataset's 6 tasks"):
        filter_tasks(tasks, limit=0)
    with pytest.raises(AvosError, match=r"dataset.scene=\['nowhere'\].*select 0 of"):
        filter_tasks(tasks, scene=["nowhere"])
    with pytest.raises(AvosError, match="the dataset holds no tasks"):
        filter_tasks([])
    msg = one_line_error(run_avos(*BOXES_ARGS, "dataset.sample=0", tasks=boxes_tasks))
    assert "dataset.sample=0 select 0 of the dataset's 6 tasks" in msg


def test_cli_reports_bad_task_files_on_one_line(tmp_path):
    d = cityavos_dir(tmp_path, BAD_TASKS[0][1])
    path = d / "target_information_605.json"
    for p in (run_avos("dataset=cityavos_605", f"dataset.data_dir={d}", f"hydra.run.dir={tmp_path / 'run'}"),
              dataset_validate(str(path))):
        msg = one_line_error(p) if p.args[1].endswith("run_avos.py") else dataset_error(p)
        assert str(path) in msg and "mission_id '2'" in msg and "initial_pos[5] (yaw)" in msg
    empty = cityavos_dir(tmp_path, tasks=[], name="empty")
    msg = one_line_error(run_avos("dataset=cityavos_605", f"dataset.data_dir={empty}", f"hydra.run.dir={tmp_path / 'r2'}"))
    assert str(empty / "target_information_605.json") in msg and "holds no tasks" in msg


@pytest.mark.parametrize("run_dir, reason", [("/proc/avos_x", "No such file or directory"),
                                             ("/etc/passwd/x", "Not a directory")])
def test_unwritable_run_dir(boxes_tasks, run_dir, reason):
    msg = one_line_error(run_avos(*BOXES_ARGS, f"hydra.run.dir={run_dir}", tasks=boxes_tasks))
    assert msg == f"avos: error: cannot write run dir {run_dir}: {reason}"


def test_unwritable_sweep_dir(boxes_tasks):
    msg = one_line_error(run_avos(*BOXES_ARGS, "-m", "hydra.sweep.dir=/proc/avos_y", "seed=0,1", tasks=boxes_tasks))
    assert msg == "avos: error: cannot write sweep dir /proc/avos_y: No such file or directory"


@pytest.mark.parametrize("args, needle", [
    (("--cfg", "job", "dataset.limit=5"), "limit: 5"),
    (("-c", "job", "dataset.sample=3"), "sample: 3"),
    (("--cfg", "all", "agent.planner.dbscan_eps=0.3"), "dbscan_eps: 0.3"),
    (("--cfg", "hydra", "dataset.limit=5"), "++dataset.limit=5"),
    (("--info", "config", "dataset.limit=5"), "limit: 5"),
    (("--info", "dataset.limit=5"), "limit: 5"),
])
def test_cfg_and_info_accept_what_a_run_accepts(args, needle):
    p = run_avos(*args)
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    assert needle in p.stdout


def test_cfg_bad_key_is_one_line():
    msg = one_line_error(run_avos("--cfg", "job", "dataset.limt=5"))
    assert "unknown key dataset.limt" in msg and "limit" in msg


@pytest.mark.parametrize("args, setting, valid", [
    (("runner.success_radius=nan",), "runner.success_radius=nan", "> 0 (metres)"),  # NaN passed `<= 0` before
    (("simulator.seed=-1",), "simulator.seed=-1", ">= 0"),
    (("agent=fbe", "agent.planner.keep=0"), "agent.planner.keep=0", ">= 1 (clusters)"),  # no frontier was ever kept
])
def test_an_out_of_range_number_is_refused_before_any_episode(tmp_path, args, setting, valid):
    out = tmp_path / "run"
    msg = one_line_error(run_avos(*args, f"hydra.run.dir={out}", timeout=120))
    assert msg == f"avos: error: invalid config {setting}; valid: {valid}"
    assert not (out / "run.json").exists() and not (out / "results.jsonl").exists()

# -- the planning fallback -----------------------------------------------------------------------

def planning(exploit=None, explore=None, feasible=(Action.GO_UP, Action.GO_FORWARD, Action.TURN_LEFT)):
    return PlanningQuery("a red car", None, tuple(feasible), exploitation=exploit, exploration=explore)


def test_planning_fallback_is_the_advice_never_stop():
    assert planning(Advice(Action.GO_UP, 0.7), Advice(Action.TURN_LEFT, 0.2)).fallback().action is Action.GO_UP
    assert planning(None, Advice(Action.TURN_LEFT, 0.2)).fallback().action is Action.TURN_LEFT
    assert planning().fallback().action is Action.GO_FORWARD
    assert planning(feasible=(Action.GO_UP, Action.TURN_LEFT)).fallback().action is Action.GO_UP
    assert planning(feasible=()).fallback().action is not Action.STOP
    q = planning(Advice(Action.GO_UP, 0.7))
    q.fallback_mode = "stop"
    assert q.fallback().action is Action.STOP  # still available when chosen


def test_stop_is_no_default_fallback():
    import yaml

    from avos_plugins.prpsearcher.planner import PlannerConfig

    assert PlannerConfig().fallback == "exploitation"
    assert yaml.safe_load((ROOT / "plugins/prpsearcher/conf/agent/prpsearcher.yaml").read_text())["planner"]["fallback"] == "exploitation"


def _all_queries(cls=Query):
    for sub in cls.__subclasses__():
        yield sub
        yield from _all_queries(sub)


def _boxes_episode(tmp_path, monkeypatch, agent="prpsearcher"):
    from hydra import compose, initialize_config_dir

    from avos_core.cli import CONF_DIR
    from avos_core.runner import Worker, run_episode

    plugins.load_plugins()
    if "testkit" not in {i.name for i in plugins.plugins()}:
        plugins.register_plugin(avos_testkit, "testkit")
    tasks = avos_testkit.write_task_file(tmp_path / "tasks", 1)
    monkeypatch.setenv("AVOS_TEST_TASKS", str(tasks))
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose(config_name="config", overrides=["simulator=boxes", "dataset=boxes_tasks", f"agent={agent}",
                                                       "simulator.width=160", "simulator.height=120"])
    w = Worker.create(cfg, None)
    sim, ag = w.slots[0]
    try:
        return run_episode(load_task_file(tasks).tasks[0], sim, ag, w.rc, None)
    finally:
        w.close()


@pytest.mark.parametrize("agent", ["prpsearcher", "stmr"])
def test_offline_llm_never_falls_back(tmp_path, monkeypatch, agent):
    import avos_plugins.baselines  # noqa: F401  (its queries must be subclasses by now)

    calls = []

    def refuse(self):
        calls.append(self.kind)
        raise AssertionError(f"fallback() of {self.kind} called")

    for cls in set(_all_queries()):
        if "fallback" in cls.__dict__:
            monkeypatch.setattr(cls, "fallback", refuse)
    res = _boxes_episode(tmp_path, monkeypatch, agent)
    assert calls == [] and res.error is None, res.error


def test_failing_llm_does_not_stop_prpsearcher(tmp_path, monkeypatch):
    """Every answer a fallback, as under an endpoint whose replies never parse: the UAV keeps flying."""
    from avos_plugins.offline_llm import OfflineLLM

    def failing(self, query, counters):
        counters["llm_fallbacks"] += 1
        return query.fallback()

    monkeypatch.setattr(OfflineLLM, "ask", failing)
    res = _boxes_episode(tmp_path, monkeypatch)
    assert res.counters["llm_fallbacks"] > 0
    assert not res.stopped and res.steps == 12  # the boxes scene's step limit
    assert Action.STOP.value not in {s["action"] for s in res.trace}


def test_an_episode_decided_mostly_by_fallbacks_is_an_error(tmp_path, monkeypatch):
    """A failing endpoint must not pass for a weak method: over runner.max_fallback_share the
    episode is an error (re-run by retry_errors), not a scored failure."""
    from avos_plugins.offline_llm import OfflineLLM

    def failing(self, query, counters):
        counters["llm_calls"] += 1
        counters["llm_fallbacks"] += 1
        return query.fallback()

    monkeypatch.setattr(OfflineLLM, "ask", failing)
    res = _boxes_episode(tmp_path, monkeypatch)
    assert res.error.startswith("FallbackShareExceeded:") and "runner.max_fallback_share=0.5" in res.error
    assert res.outcome == "error" and not res.success and res.steps == 12 and len(res.trace) == 12


def test_fallback_share_rule(monkeypatch):
    from avos_core.config import RunnerConfig
    from avos_core.runner import _mostly_fallbacks

    rc = RunnerConfig()
    assert _mostly_fallbacks({"llm_calls": 10, "llm_fallbacks": 5}, rc) is None  # half is not "mostly"
    assert _mostly_fallbacks({"llm_calls": 10, "llm_fallbacks": 6}, rc).startswith("FallbackShareExceeded: 6 of 10")
    assert _mostly_fallbacks({}, rc) is None
    assert _mostly_fallbacks({"llm_calls": 10, "llm_fallbacks": 10}, RunnerConfig(max_fallback_share=None)) is None


def test_an_option_one_level_off_is_refused(tmp_path, boxes_tasks):
    """`agent.llm.x` for `llm.x` composes (Hydra appends the key) and used to be ignored in silence."""
    p = run_avos(*BOXES_ARGS, "+agent.llm.inspiration=1", f"hydra.run.dir={tmp_path / 'run'}", tasks=boxes_tasks)
    msg = one_line_error(p)
    assert "agent.llm" in msg and "perceiver, reasoner, planner" in msg
    assert not (tmp_path / "run" / "results.jsonl").exists()
