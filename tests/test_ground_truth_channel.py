"""The ground-truth side channel is closed (issue 19).

Before, a generated citysim task handed its agent `TaskView.target_image_path =
target_image/scene1/city<seed>_obj<target id>.png` and every `Observation` carried the
simulator's per-pixel instance ids: an agent could read the target id from the file name and
find the target's pixels with no model call. Now the agent gets the target image as pixels, the
observation has RGB, depth, pose and intrinsics only, and the instance ids reach only a
privileged segmenter (`gt`), permuted per episode, whose detections carry no id.

- a cheating probe (a planner registered here) that used that channel finds the target on the
  inputs agents used to get, and nothing on what they get now;
- every agent config flies the same trajectory on citysim when the target's object id is swapped
  with another object's in view and when the target image file is renamed;
- nothing an agent holds reaches the simulator, a `Task` or a ground-truth frame (except inside
  the privileged segmenter), and only simulators and the gt segmenter mention the privileged API;
- a run with the gt segmenter records `privileged_perception: true` on every episode.
"""
from __future__ import annotations

import copy
import dataclasses
import re
import shutil
import threading
import types
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

import avos_testkit
from avos_core import plugins
from avos_core.cli import CONF_DIR, group_options
from avos_core.hookspecs import hookimpl
from avos_core.images import write_png
from avos_core.interfaces import Agent, Perceiver, Planner, Reasoner, Segmenter, Simulator
from avos_core.runner import Worker, run_episode
from avos_core.types import Action, Decision, Intrinsics, Observation, Pose, Segmentation, Task, TaskView
from conftest import read_jsonl, run_avos
from avos_plugins.citysim import sim as simmod
from avos_plugins.citysim.builder import build_city
from avos_plugins.citysim.city import VOCABULARY
from avos_plugins.citysim.render import Renderer, target_image
from avos_plugins.citysim.scenes import scene_info

ROOT = Path(__file__).resolve().parent.parent
# agent=human waits for a person at each step: tests/test_web.py flies it through its page
AGENTS = [a for a in group_options("agent") if a != "human"]
TARGET = 258  # a white car of citysim scene 1, city seed 0, seen from START with other objects in view
START = Pose(-2.0, 20.0, 6.0, 180.0, 0.0)
SMALL = ["simulator.width=160", "simulator.height=120", "simulator.threads=1", "runner.save_trace=true",
         "runner.step_limit=6"]


class ProbePlanner(Planner):
    """Cheats through the old channel: the object id from the image path, looked up in the instance ids."""

    name = "isolation_probe"

    def reset(self, task, memory) -> None:
        m = re.search(r"_obj(\d+)\.png$", str(getattr(task, "target_image_path", "")))
        self.target_id = int(m.group(1)) if m else None
        self.found = 0

    def plan(self, obs, memory) -> Decision:
        seg = getattr(obs, "segmentation", None)
        if self.target_id is not None and seg is not None:
            self.found += int(np.count_nonzero(seg.instance == self.target_id))
        return Decision(Action.TURN_LEFT, target_identified=self.found > 0)


probe_plugin = types.SimpleNamespace(register_planners=hookimpl(lambda register: register(ProbePlanner)))


@pytest.fixture(scope="module", autouse=True)
def registered():
    plugins.load_plugins()
    names = {i.name for i in plugins.plugins()}
    if "testkit" not in names:
        plugins.register_plugin(avos_testkit, "testkit")
    if "isolation_probe" not in names:
        plugins.register_plugin(probe_plugin, "isolation_probe")
    yield
    # the probe is an object, not an importable module: left registered, later tests that start
    # worker processes (which re-import hand-registered plugins by module name) would fail
    plugins.unregister_plugin("isolation_probe")


@pytest.fixture(scope="module")
def images(tmp_path_factory) -> tuple[Path, Path]:
    """The target's image under the old generator's name (scene, city seed, object id) and renamed."""
    root = tmp_path_factory.mktemp("images")
    old = root / "target_image" / "scene1" / f"city0_obj{TARGET}.png"
    write_png(old, target_image(build_city("1", 0), TARGET, 200, 150))
    renamed = root / "renamed" / "0d9f3c.png"
    renamed.parent.mkdir()
    shutil.copy(old, renamed)
    return old, renamed


def citysim_task(image: Path, target_id: int = TARGET) -> Task:
    obj = build_city("1", 0).object(TARGET)
    return Task("1", scene_info("1"), "easy", str(image), "a white car", tuple(float(v) for v in obj.center), START,
                "vehicle", 30.0, source="", extras={"scene_seed": 0, "target_id": target_id})


def partner() -> int:
    """The object with the most pixels in the start view besides the target and the ground."""
    city = build_city("1", 0)
    inst = Renderer(city, nthreads=1).instance(START)
    ids, counts = np.unique(inst[inst >= 0], return_counts=True)
    keep = [(c, int(i)) for i, c in zip(ids, counts) if i not in (TARGET, city.outskirts_id)]
    return max(keep)[1]


def relabelled_city(mapping: dict[int, int]):
    """City 1/0 with its objects renumbered by `mapping` (a bijection; geometry, looks and classes unchanged)."""
    city = build_city("1", 0)
    n = 1 + max(max(mapping), max(o.id for o in city.objects))
    lut = np.arange(n + 1) - 1  # at id + 1, so -1 stays -1
    for k, v in mapping.items():
        lut[k + 1] = v
    out = copy.copy(city)
    out.tri_ids = city.tri_ids.copy()
    out.tri_ids[:, 0] = lut[city.tri_ids[:, 0] + 1]
    out.objects = [dataclasses.replace(o, id=int(lut[o.id + 1]),
                                       attrs=dict(o.attrs, near_ids=[int(lut[i + 1]) for i in o.attrs.get("near_ids", [])]))
                   for o in city.objects]
    out._by_id = {o.id: o for o in out.objects}
    out.outskirts_id = int(lut[city.outskirts_id + 1])
    out._lock = threading.Lock()
    out.__dict__.pop("_render_tables", None)
    return out


def swapped_city(a: int, b: int):
    """City 1/0 with objects a and b trading instance ids."""
    return relabelled_city({a: b, b: a})


def shuffled_ids(seed: int = 7) -> dict[int, int]:
    """Every object of city 1/0 renumbered at random (ids no longer follow generation order)."""
    ids = sorted(o.id for o in build_city("1", 0).objects)
    return {int(a): int(b) for a, b in zip(ids, np.random.default_rng(seed).permutation(ids))}


def citysim_worker(agent: str, *extra: str) -> Worker:
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose(config_name="config", overrides=["simulator=citysim", f"agent={agent}", *SMALL, *extra])
    return Worker.create(cfg, None)


def flown(worker: Worker, task: Task) -> list:
    sim, agent = worker.slots[0]
    res = run_episode(task, sim, agent, worker.rc)
    assert res.error is None, res.error
    return [(t["action"], t["pose"], t["identified"]) for t in res.trace]


def view_strings(view: TaskView) -> list[str]:
    out = []
    for f in dataclasses.fields(view):
        v = getattr(view, f.name)
        if dataclasses.is_dataclass(v):
            out += [str(getattr(v, g.name)) for g in dataclasses.fields(v)]
        elif not isinstance(v, np.ndarray):
            out.append(str(v))
    return out


def test_the_probe_found_the_target_through_the_old_channel_and_finds_nothing_now(images, monkeypatch):
    old_image, _ = images
    task = citysim_task(old_image)
    city = build_city("1", 0)
    # what agents were given before: the path with the object id, and the raw instance ids per observation
    before_view = types.SimpleNamespace(target_image_path=str(old_image))
    raw_inst = Renderer(city, nthreads=1).render(START)[2]
    before_obs = types.SimpleNamespace(segmentation=Segmentation(raw_inst, raw_inst * 0, VOCABULARY))
    probe = ProbePlanner(None)
    probe.reset(before_view, None)
    assert probe.target_id == TARGET
    assert probe.plan(before_obs, None).target_identified and probe.found > 30  # perfect localisation, no model call

    # now: the same task file name, through the runner
    w = citysim_worker("random_walk", "~llm")
    sim, _ = w.slots[0]
    seen: list = []

    class Recording(ProbePlanner):
        def plan(self, obs, memory):
            seen.append(obs)
            return super().plan(obs, memory)

    cls = plugins.get("planner", "isolation_probe")
    assert cls is ProbePlanner
    agent = Agent("probe", Perceiver(None, segmenter=w.slots[0][1].planner.segmenter), Reasoner(None),
                  Recording(None, segmenter=w.slots[0][1].planner.segmenter))
    res = run_episode(task, sim, agent, w.rc)
    w.close()
    assert res.error is None and not res.stopped and agent.planner.found == 0
    assert agent.planner.target_id is None  # nothing in the TaskView names the object
    view = agent.memory.task
    assert isinstance(view, TaskView) and not hasattr(view, "target_image_path")
    assert not any(str(TARGET) in s for s in view_strings(view)), view_strings(view)
    assert not any(isinstance(getattr(view, f.name), (str, Path)) and "/" in str(getattr(view, f.name))
                   for f in dataclasses.fields(view))  # no path at all
    assert np.array_equal(view.load_target_image(), target_image(city, TARGET, 200, 150))  # the pixels arrive
    assert seen and all(not hasattr(o, "segmentation") for o in seen)
    assert {f.name for f in dataclasses.fields(Observation)} == {"rgb", "depth", "pose", "intrinsics", "max_depth"}


def test_privileged_ids_are_permuted_per_episode(images):
    sim = simmod.CitySim(simmod.CitySimConfig(width=160, height=120, threads=1))
    raw = Renderer(build_city("1", 0), Intrinsics().scaled(160, 120), nthreads=1).render(START)[2]
    sim.reset(citysim_task(images[0]))
    a = sim.privileged_frame()
    sim.reset(dataclasses.replace(citysim_task(images[0]), id="2"))
    b = sim.privileged_frame()
    sim.close()
    assert a.pose == START and a.instance.shape == raw.shape
    target_pixels = raw == TARGET
    assert len(np.unique(a.instance[target_pixels])) == 1  # a bijection: the same pixels, another number
    assert not np.array_equal(a.instance, raw) and not np.array_equal(a.instance, b.instance)
    assert np.array_equal(a.instance < 0, raw < 0)


@pytest.mark.parametrize("agent", AGENTS)
def test_citysim_trajectory_ignores_the_target_id_and_the_image_name(agent, images, monkeypatch):
    old_image, renamed = images
    base_worker = citysim_worker(agent)
    base = flown(base_worker, citysim_task(old_image))
    base_worker.close()
    assert len(base) >= 1
    other, shuffle = partner(), shuffled_ids()
    for city, target_id in ((swapped_city(TARGET, other), other), (relabelled_city(shuffle), shuffle[TARGET])):
        monkeypatch.setattr(simmod, "build_city", lambda scene_id, seed, c=city: c)
        w = citysim_worker(agent)
        sim, _ = w.slots[0]
        again = flown(w, citysim_task(renamed, target_id=target_id))  # the target carries another id, the image another name
        assert sim.target_id == target_id != TARGET and sim.city is city
        w.close()
        assert again == base, f"agent {agent} flew differently when the target's id or image name changed"


def _reachable(root, limit: int = 20000) -> list:
    """Objects reachable from `root` through attributes, containers and closures (not numpy arrays)."""
    seen, out, todo = set(), [], [root]
    while todo and len(seen) < limit:
        x = todo.pop()
        if id(x) in seen or isinstance(x, (str, bytes, int, float, bool, type(None), np.ndarray, type, types.ModuleType)):
            continue
        seen.add(id(x))
        out.append(x)
        if isinstance(x, dict):
            todo += list(x.keys()) + list(x.values())
        elif isinstance(x, (list, tuple, set, frozenset)):
            todo += list(x)
        elif isinstance(x, Segmenter) and getattr(x, "privileged", False):
            continue  # holds the ground-truth frame by design; stages see only its Detections
        else:
            if hasattr(x, "__dict__"):
                todo += list(vars(x).values())
            if dataclasses.is_dataclass(x) and not isinstance(x, type):
                todo += [getattr(x, f.name) for f in dataclasses.fields(x)]
            if isinstance(x, types.FunctionType) and x.__closure__:
                todo += [c.cell_contents for c in x.__closure__ if c.cell_contents is not None]
            if isinstance(x, types.MethodType):
                todo.append(x.__self__)
    return out


@pytest.mark.parametrize("agent", AGENTS)
def test_nothing_an_agent_holds_reaches_the_simulator_or_ground_truth(agent, boxes_tasks, monkeypatch):
    from test_core_isolation import worker_for

    from avos_core.tasks import load_task_file

    w = worker_for(agent, boxes_tasks, monkeypatch)
    sim, ag = w.slots[0]
    run_episode(load_task_file(boxes_tasks).tasks[0], sim, ag, w.rc)
    w.close()
    bad = [type(x).__name__ for x in _reachable(ag) if isinstance(x, (Simulator, Task, Segmentation))]
    assert not bad, f"agent {agent} can reach {sorted(set(bad))}"


def test_only_simulators_and_the_gt_segmenter_touch_the_privileged_api():
    allowed = {"citysim", "airsim", "gt_segmenter"}
    for path in sorted((ROOT / "plugins").rglob("*.py")):
        pkg = path.relative_to(ROOT / "plugins").parts[0]
        text = path.read_text()
        hits = [w for w in ("privileged_frame", "observe_privileged", "Segmentation", ".segmentation") if w in text]
        assert pkg in allowed or not hits, f"{path.relative_to(ROOT)} uses {hits}: ground truth is for simulators and the gt segmenter"


def test_privileged_perception_is_recorded_on_every_episode_and_shown(boxes_tasks, tmp_path):
    common = ("simulator=boxes", "dataset=boxes_tasks", "runner.progress=false", "dataset.limit=2")
    run_avos(*common, "agent=prpsearcher", f"hydra.run.dir={tmp_path / 'gt'}", tasks=boxes_tasks, check=True)
    recs = read_jsonl(tmp_path / "gt" / "results.jsonl")
    assert len(recs) == 2 and all(r["privileged_perception"] is True for r in recs)
    # the random walk is handed the gt segmenter too, but never asks it: no ground-truth perception in its numbers
    run_avos(*common, "agent=random_walk", f"hydra.run.dir={tmp_path / 're'}", tasks=boxes_tasks, check=True)
    recs = read_jsonl(tmp_path / "re" / "results.jsonl")
    assert len(recs) == 2 and all(r["privileged_perception"] is False for r in recs)
    run_avos(*common, "agent=random_walk", "~llm", "~segmenter", f"hydra.run.dir={tmp_path / 'none'}",
             tasks=boxes_tasks, check=True)
    recs = read_jsonl(tmp_path / "none" / "results.jsonl")
    assert len(recs) == 2 and all(r["privileged_perception"] is False for r in recs)
    info = next(i for i in plugins.plugins() if "segmenter" in i.registers and "gt" in i.registers["segmenter"])
    assert "segmenter gt" in info.privileged
    assert "gt (privileged" in plugins.registers_text(info)
