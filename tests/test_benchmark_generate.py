"""The generator on real citysim cities: determinism, the cache, validity of every task
(flown in the simulator), look-alike distractors of hard targets, the visibility oracle."""
import filecmp
import json
import re
from pathlib import Path

import numpy as np
import pytest

from avos_core.errors import AvosError
from avos_core.tasks import load_task_file
from avos_plugins.cityavos.validate import validate_task_file
from avos_core.types import Pose
from avos_plugins.citysim.benchmark import dataset as D
from avos_plugins.citysim.benchmark import describe
from avos_plugins.citysim.benchmark.generate import CityContext, default_params, generate
from avos_plugins.citysim.benchmark.lattice import path_actions, shortest_path
from avos_plugins.citysim.benchmark.plan import TaskSpec
from avos_plugins.citysim.benchmark.visibility import VisibleCounter
from avos_plugins.citysim.render import Renderer
from avos_plugins.citysim.sim import CitySim, CitySimConfig

# Scene 1 is the smallest and fastest city: 9 easy tasks of a 48-task plan.
CFG = dict(size=48, subset=False, seed=0, scenes=["1"], workers=1, progress=False)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def cached_file(cache):
    ds = D.CitysimDataset(D.CitysimDatasetConfig(cache_dir=str(cache), **CFG))
    return ds.path()


@pytest.fixture(scope="module")
def tasks(cached_file):
    return load_task_file(cached_file).tasks


@pytest.fixture(scope="module")
def ctx(tasks):
    return CityContext("1", int(tasks[0].extras["scene_seed"]), default_params(0))


def test_same_seed_same_bytes(cached_file, tmp_path):
    generate(size=48, seed=0, out=tmp_path / "again", scenes=["1"], workers=1, progress=False)
    a, b = cached_file.parent, tmp_path / "again"
    names = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert len([n for n in names if n.suffix == ".png"]) >= 1
    for n in names:
        assert filecmp.cmp(a / n, b / n, shallow=False), f"{n} differs between two runs with one seed"


def test_task_file_loads_with_the_avos_fields(cached_file, tasks):
    assert len(tasks) == 9 and {t.scene.scene_id for t in tasks} == {"1"}
    raw = json.loads(cached_file.read_text())
    assert set(raw[0]) == {"mission_id", "scene_id", "mission_grade", "initial_pos", "target_pos", "target_text",
                           "target_image_path", "category", "difficulty", "optimal_path_length", "scene_seed",
                           "distractor_ids", "target_id", "frame"}
    for r in raw:  # image names say nothing about the object, the city seed or the scene
        assert re.fullmatch(r"target_image/[0-9a-f]{16}\.png", r["target_image_path"]), r["target_image_path"]
    for t in tasks:
        assert t.extras["frame"] == "enu" and t.difficulty == "easy" and t.category
        assert t.optimal_path_length and t.optimal_path_length > 0
        assert Path(t.target_image_path).read_bytes()[:4] == b"\x89PNG"
        assert t.scene.step_x == 10 and t.scene.x_max == 35
    assert validate_task_file(cached_file).findings == []
    report = json.loads((cached_file.parent / "generation_report.json").read_text())
    assert report["n_tasks"] == 9 and "regenerated" in report


def test_the_cache_is_reused_and_holds_the_subset(cache, cached_file, monkeypatch):
    import avos_plugins.citysim.benchmark.generate as G

    def boom(**kw):
        raise AssertionError("generated again although the cache holds it")

    monkeypatch.setattr(G, "generate", boom)
    assert D.CitysimDataset(D.CitysimDatasetConfig(cache_dir=str(cache), **CFG)).path() == cached_file
    sub = D.CitysimDataset(D.CitysimDatasetConfig(cache_dir=str(cache), **{**CFG, "subset": True})).path()
    assert sub.parent == cached_file.parent and sub != cached_file
    monkeypatch.setenv("AVOS_CACHE", str(cache / "elsewhere"))
    assert D.cache_root() == cache / "elsewhere"
    with pytest.raises(AvosError, match="dataset.size"):
        D.CitysimDataset(D.CitysimDatasetConfig(size=5))


def test_every_task_flies_its_optimal_path_to_a_success(tasks, ctx):
    sim = CitySim(CitySimConfig(threads=1))
    for t in tasks[:6]:  # every step renders a full frame: six tasks keep the test quick
        obj = ctx.city.object(t.extras["target_id"])
        start = ctx.lattice.index(t.start_pose.position)
        res = shortest_path(ctx.lattice, start, ctx.blocked, ctx.goal_test(obj), 400)
        assert res.length == pytest.approx(t.optimal_path_length)
        sim.reset(t)
        flown = 0.0
        for a in path_actions(ctx.lattice, res.nodes, t.start_pose.yaw, res.goal_yaw)[:-1]:
            before = sim.pose.position
            out = sim.step(a)
            assert out.refused is None, f"task {t.id}: {a.value} refused ({out.refused})"
            flown += float(np.linalg.norm(sim.pose.position - before))
        assert flown == pytest.approx(t.optimal_path_length)
        assert np.linalg.norm(sim.pose.position - np.asarray(t.target_position)) <= 20.0
        assert sim.target_visible(), f"task {t.id}: target not visible at the end of its optimal path"
        # and the start itself is not already a success
        assert np.linalg.norm(t.start_pose.position - np.asarray(t.target_position)) > 20.0


def test_unique_targets_of_easy_tasks(tasks, ctx):
    for t in tasks:
        obj = ctx.city.object(t.extras["target_id"])
        assert t.extras["distractor_ids"] == []
        sc = ctx.city.scene  # the scene's bounds grown by the success radius
        inside = [o for o in ctx.city.objects if o.category and sc.x_min - 20 <= o.center[0] <= sc.x_max + 20
                  and sc.y_min - 20 <= o.center[1] <= sc.y_max + 20]
        assert sum(describe.look(o) == describe.look(obj) for o in inside) == 1


def test_hard_tasks_have_lookalikes_that_only_the_context_separates(ctx, tmp_path):
    made = 0
    for cat in ("vehicle", "facility", "building"):
        for slot in range(3):
            spec = TaskSpec(index=900 + made, difficulty="hard", category=cat, scene_id="1", city=0,
                            scene_seed=ctx.scene_seed, slot=slot)
            rec, _ = ctx.make_task(spec, tmp_path, 0)
            if rec is None:
                continue
            made += 1
            obj = ctx.city.object(rec["target_id"])
            twins = [ctx.city.object(i) for i in rec["distractor_ids"]]
            assert twins and all(describe.look(o) == describe.look(obj) for o in twins)
            near = describe.distinguishing_context(ctx.city, obj, rec["distractor_ids"])
            assert near is not None and near.id in obj.attrs["near_ids"]
            key = describe.context_key(near)
            for o in twins:
                assert key not in {describe.context_key(n) for n in describe._context_objects(ctx.city, o)}
            assert rec["target_text"].endswith(describe.noun(near)), rec["target_text"]
            assert rec["mission_grade"] == "3"
    assert made >= 3


def test_fast_visibility_equals_the_renderer(ctx):
    r = Renderer(ctx.city, nthreads=1)
    vc = VisibleCounter(ctx.city, r)
    rng = np.random.default_rng(1)
    objs = [o for o in ctx.city.objects if o.category and o.attrs.get("in_bounds")]
    seen = 0
    for o in [objs[i] for i in rng.choice(len(objs), 25, replace=False)]:
        a = rng.uniform(0, 2 * np.pi)
        eye = o.center + np.array([np.cos(a) * 12, np.sin(a) * 12, 4.0])
        yaw = float(np.degrees(np.arctan2(o.center[1] - eye[1], o.center[0] - eye[0])))
        pose = Pose(*eye, yaw=yaw, pitch=-10.0)
        full = r.count_visible(pose, o.id)
        assert vc.count(pose, o) == full
        seen += full > 0
    assert seen >= 10


def test_a_nonempty_output_folder_is_refused(tmp_path):
    (tmp_path / "x").write_text("keep me")
    with pytest.raises(AvosError, match="not empty"):
        generate(size=48, out=tmp_path, scenes=["1"], workers=1, progress=False)


def test_subset_alone_equals_the_full_benchmarks_subset(cached_file, tmp_path):
    generate(size=48, seed=0, out=tmp_path / "sub", subset_only=True, scenes=["1"], workers=1, progress=False)
    full_dir, sub_dir = cached_file.parent, tmp_path / "sub"
    (sub_file,) = sub_dir.glob("target_information_*.json")
    assert sub_file.read_bytes() == (full_dir / sub_file.name).read_bytes()
    for img in (sub_dir / "target_image").rglob("*.png"):
        assert img.read_bytes() == (full_dir / img.relative_to(sub_dir)).read_bytes()


def test_a_leftover_partial_link_does_not_stop_generation(tmp_path, monkeypatch):
    """A copied cache (bench_main_table's links every entry) may hold a link where the half-written
    folder goes; generation removes the link, not what it points at, and goes on."""
    from avos_plugins.citysim.benchmark import generate as G

    def fake(size, seed, out, subset_only, workers, progress, scenes):
        Path(out).mkdir()
        (Path(out) / "target_information_605.json").write_text("[]")

    monkeypatch.setattr(G, "generate", fake)
    root, elsewhere = tmp_path / "cache", tmp_path / "elsewhere"
    root.mkdir()
    elsewhere.mkdir()
    (elsewhere / "kept").write_text("x")
    (root / f".{D.cache_key(2420, True, 0)}.partial").symlink_to(elsewhere)
    path = D.ensure_generated(2420, True, 0, root, progress=False)
    assert path.name == "target_information_605.json" and path.parent == root / D.cache_key(2420, True, 0)
    assert (elsewhere / "kept").exists()
