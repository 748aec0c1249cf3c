"""Agents never read ground truth, and the package boundaries hold.

Every agent config in conf/agent/ flies the same episodes on the boxes world: with the real
task; with the target position and simulator-only extras changed; and with the target's
instance id swapped with another box's and the target image file renamed (to a name that spells
out the object id). An agent that reads ground truth would fly differently; the trajectories
must be identical. tests/test_ground_truth_channel.py does the same on citysim and keeps a
cheating probe agent.
"""
import ast
import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

import avos_testkit
from avos_core import plugins
from avos_core.cli import CONF_DIR, group_options
from avos_core.runner import Worker, run_episode
from avos_core.tasks import load_task_file
from avos_core.types import Task, TaskView

ROOT = Path(__file__).resolve().parent.parent
# agent=human waits for a person at each step: tests/test_web.py flies it through its page
AGENTS = [a for a in group_options("agent") if a != "human"]


@pytest.fixture(scope="module", autouse=True)
def testkit():
    plugins.load_plugins()
    if "testkit" not in {i.name for i in plugins.plugins()}:
        plugins.register_plugin(avos_testkit, "testkit")
    yield


def worker_for(agent: str, tasks_path: Path, monkeypatch, *extra: str) -> Worker:
    monkeypatch.setenv("AVOS_TEST_TASKS", str(tasks_path))
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose(config_name="config", overrides=[
            "simulator=boxes", "dataset=boxes_tasks", f"agent={agent}", "runner.save_trace=true", *extra])
    return Worker.create(cfg, None)


def perturbed(task: Task) -> Task:
    x, y, z = task.target_position
    extras = dict(task.extras, target_instance=1, distractor_ids=[99], target_id=12345)
    return dataclasses.replace(task, target_position=(-x + 3.0, y - 17.0, z + 9.0), extras=extras,
                               optimal_path_length=999.0)


def renamed(task: Task) -> Task:
    """The target (the car, box 3) now has instance id 2 (the second building has 3), and its image
    a name with the ids in it; run with `+simulator.ids=[1,3,2]`."""
    old = Path(task.target_image_path)
    new = old.parent / "scene_b1_seed0_obj2.png"
    if not new.exists():
        shutil.copy(old, new)
    return dataclasses.replace(task, target_image_path=str(new), extras=dict(task.extras, target_instance=2, target_id=2))


def flown(worker: Worker, task: Task) -> list:
    sim, agent = worker.slots[0]
    res = run_episode(task, sim, agent, worker.rc)
    return [(t["action"], t["pose"], t["identified"]) for t in res.trace]


@pytest.mark.parametrize("agent", AGENTS)
def test_trajectory_does_not_depend_on_ground_truth(agent, boxes_tasks, monkeypatch):
    worker = worker_for(agent, boxes_tasks, monkeypatch)
    swapped = worker_for(agent, boxes_tasks, monkeypatch, "+simulator.ids=[1,3,2]")
    try:
        for task in load_task_file(boxes_tasks).tasks[:3]:
            a = flown(worker, task)
            b = flown(worker, perturbed(task))
            assert a == b, f"agent {agent} flew differently when only ground truth changed (task {task.id})"
            c = flown(swapped, renamed(task))
            assert a == c, f"agent {agent} flew differently when the target's id or image name changed (task {task.id})"
            assert len(a) >= 1
    finally:
        worker.close()
        swapped.close()


def test_task_view_has_no_ground_truth(boxes_tasks):
    task = load_task_file(boxes_tasks).tasks[0]
    view = task.view()
    assert isinstance(view, TaskView)
    names = {f.name for f in dataclasses.fields(view)}
    assert not names & {"target_position", "extras", "optimal_path_length", "target_image_path", "source"}
    assert not hasattr(view, "target_position") and not hasattr(view, "target_image_path")
    img = view.load_target_image()
    assert img.dtype == np.uint8 and img.shape == (8, 8, 3)
    img[:] = 0  # a private copy: the next stage still gets the task's pixels
    assert view.load_target_image().max() > 0


def _imports(path: Path) -> set[str]:
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
    return out


def _from(path: Path, *layers: str) -> list[str]:
    return [m for m in _imports(path) if m.split(".")[0] in layers]


def test_the_core_imports_neither_the_library_nor_plugins():
    for path in (ROOT / "avos_core").rglob("*.py"):
        bad = _from(path, "avos_plugins", "avos_nav")
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}: avos_core depends on nothing above it"


def test_the_navigation_library_imports_only_the_core():
    for path in (ROOT / "avos_nav").rglob("*.py"):
        bad = _from(path, "avos_plugins")
        assert not bad, f"{path.relative_to(ROOT)} imports {bad}: avos_nav may use avos_core, never a plugin"


def test_plugins_import_only_the_core_and_themselves():
    for pkg in sorted(p for p in (ROOT / "plugins").iterdir() if (p / "__init__.py").exists()):
        for path in pkg.rglob("*.py"):
            others = [m for m in _imports(path)
                      if m.startswith("avos_plugins.") and m.split(".")[1] != pkg.name]
            assert not others, f"{path.relative_to(ROOT)} imports another plugin's modules: {others}"


def _code_lines(path: Path) -> int:
    """Lines with code, as cloc counts Python: blank lines, comments and docstrings are not code."""
    src = path.read_text()
    doc: set[int] = set()
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
                doc.update(range(first.lineno, first.end_lineno + 1))
    return sum(1 for i, line in enumerate(src.splitlines(), 1)
               if i not in doc and line.strip() and not line.lstrip().startswith("#"))


CORE_CAP = 2500  # issue 13: the core holds contracts and machinery; method code lives above it


def test_the_core_stays_thin():
    n = sum(_code_lines(p) for p in (ROOT / "avos_core").rglob("*.py"))
    assert n <= CORE_CAP, (f"avos_core has {n} lines of code (cloc's count), over its cap of {CORE_CAP}: "
                           "code that a method or a few plugins need belongs in avos_nav or the plugin")
