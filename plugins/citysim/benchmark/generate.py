"""The citysim benchmark generator: plan -> per-city jobs (in processes) -> validated task files.

Per task: pick a target in the planned city that fits the difficulty rule, describe it, render
its close-up image, pick a free start pose, and compute the optimal path length l (lattice.py)
to a pose within the success radius from which the target is visible. A task that fails
(no fitting target, blocked start, target unreachable or never visible, path longer than the
step limit) is regenerated with the next attempt; the report counts them.
"""
from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing as mp
from collections import Counter
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Optional

import numpy as np

from avos_core.config import RunnerConfig
from avos_core.errors import AvosError
from avos_core.images import write_png
from avos_core.types import CATEGORIES, DIFFICULTIES, Intrinsics, Pose

from avos_plugins.citysim.benchmark.lattice import YAWS, Lattice, count_actions, shortest_path
from avos_plugins.citysim.benchmark.plan import (FILES_VERSION, GENERATOR_VERSION, SUBSET_FRACTION, TaskSpec, derive_seed,
                                            fallbacks, plan, stratified_subset)
from avos_plugins.citysim.benchmark.visibility import VisibleCounter

GRADE = {"easy": "1", "medium": "2", "hard": "3"}
CATEGORY_CLASSES = {
    "building": ("building",),
    "vehicle": ("car", "police car", "truck", "jeep"),
    "shop": ("shop",),
    "billboard": ("billboard", "poster"),
    "sign": ("sign", "signboard"),
    "facility": ("bus station", "garbage station", "vending machine", "fire hydrant", "bench", "pavilion", "railing",
                 "cabinet"),
}
CLASS_CATEGORY = {cls: cat for cat, classes in CATEGORY_CLASSES.items() for cls in classes}
MAX_ATTEMPTS = 8  # per task and city before the task moves to the scene's next city
IMAGE_SIZE = (400, 300)  # target image width, height (the published ones are a few hundred pixels)


def image_renderer() -> str:
    """The renderer that draws target images: citysim's default (`simulator.renderer`); it keys the cache."""
    from avos_plugins.citysim.sim import CitySimConfig

    return CitySimConfig().renderer


@dataclass(frozen=True)
class GenParams:
    """What the generated files depend on besides the plan."""

    seed: int
    success_radius: float
    clearance: float
    min_target_pixels: int
    camera_pitch: float  # degrees; the start pose's pitch, kept by the simulator for the whole episode
    min_start_distance: float  # metres from the target, horizontally, at least


def default_params(seed: int) -> GenParams:
    """The simulator's and runner's defaults: the oracle that judges episodes is the one used here."""
    from avos_plugins.citysim.sim import CitySimConfig

    sim = CitySimConfig()
    return GenParams(seed=seed, success_radius=RunnerConfig().success_radius, clearance=sim.clearance,
                     min_target_pixels=sim.min_target_pixels, camera_pitch=0.0,
                     min_start_distance=RunnerConfig().success_radius + 10.0)


class CityContext:
    """One built city and everything shared by the tasks drawn from it."""

    def __init__(self, scene_id: str, scene_seed: int, params: GenParams):
        from avos_plugins.citysim.builder import build_city
        from avos_plugins.citysim.render import Renderer
        from avos_plugins.citysim.scenes import scene_info

        from avos_plugins.citysim.benchmark import describe

        self.describe = describe
        self.params = params
        self.city = build_city(scene_id, scene_seed)
        self.info = scene_info(scene_id)
        self.scene_id, self.scene_seed = scene_id, scene_seed
        # one thread: the generator runs one process per core
        self.renderer = Renderer(self.city, Intrinsics(), nthreads=1)
        self.lattice = Lattice(self.info)
        self.free = self._free_nodes(self.lattice.positions)
        self.counter = VisibleCounter(self.city, self.renderer)
        self.edges = np.full((self.lattice.n, 6), -1, np.int8)  # per node and move: -1 unknown, 0 free, 1 blocked
        self.visible: dict[tuple[int, int, float], bool] = {}
        self._viable: dict[int, bool] = {}
        self.looks = describe.look_groups(self.city)
        self._candidates: dict[tuple[str, str], list[int]] = {}
        self._images: dict[int, str] = {}  # object id -> its target image's file name

    def _free_nodes(self, P: np.ndarray) -> np.ndarray:
        """Nodes clear of every surface and not inside a closed object (`City.inside`)."""
        return np.asarray(self.city.point_clear(P, self.params.clearance), bool) & ~self.city.inside(P)

    def blocked(self, S: np.ndarray, T: np.ndarray, K: np.ndarray) -> np.ndarray:
        """Which lattice moves S[i] -> T[i] (direction K[i]) the simulator refuses; cached per city.

        A move whose midpoint is farther than half its length plus the clearance from every
        surface cannot come within the clearance anywhere (one distance query); the others go
        through the simulator's own `City.moves_blocked`.
        """
        import open3d as o3d

        state = self.edges[S, K]
        todo = np.flatnonzero(state < 0)
        if len(todo):
            P0, P1 = self.lattice.positions[S[todo]], self.lattice.positions[T[todo]]
            mid = ((P0 + P1) / 2).astype(np.float32)
            dist = self.city.raycasting_scene.compute_distance(o3d.core.Tensor(mid), nthreads=1).numpy()
            half = np.linalg.norm(P1 - P0, axis=1) / 2
            res = np.zeros(len(todo), np.int8)
            unsure = dist <= half + self.params.clearance + 0.05
            if unsure.any():
                res[unsure] = np.asarray(self.city.moves_blocked(P0[unsure], P1[unsure], self.params.clearance), np.int8)
            # only this direction: the swept test is not exactly symmetric at its ends
            self.edges[S[todo], K[todo]] = res
            state = self.edges[S, K]
        return state == 1

    def candidates(self, difficulty: str, category: str) -> list[int]:
        """Object ids that fit the difficulty rule for this category, in a city-seeded order."""
        key = (difficulty, category)
        if key not in self._candidates:
            info, r = self.info, self.params.success_radius
            out = []
            for o in self.city.objects:
                if CLASS_CATEGORY.get(o.cls) != category:
                    continue
                c = np.asarray(o.center, float)
                # a target farther than the radius from every flyable position can never be a success
                gap = np.maximum(0.0, np.maximum(info.bounds_min - c, c - info.bounds_max))
                if float(np.linalg.norm(gap)) > r * 0.75:
                    continue
                twins = self.looks.get(o.id, [])
                if difficulty == "hard":
                    if twins and self.describe.distinguishing_context(self.city, o, twins) is not None:
                        out.append(o.id)
                elif not twins:
                    out.append(o.id)
            rng = np.random.default_rng(derive_seed("candidates", self.params.seed, self.scene_id, self.scene_seed,
                                                    difficulty, category))
            self._candidates[key] = [out[i] for i in rng.permutation(len(out))]
        return self._candidates[key]

    def target_visible(self, node: int, yaw: float, obj) -> bool:
        key = (node, obj.id, yaw)
        if key not in self.visible:
            p = self.lattice.positions[node]
            pose = Pose(float(p[0]), float(p[1]), float(p[2]), yaw=yaw, pitch=self.params.camera_pitch)
            self.visible[key] = self.counter.visible(pose, obj, self.params.min_target_pixels)
        return self.visible[key]

    @staticmethod
    def target_pos(obj) -> np.ndarray:
        """The target position as the task file states it (the runner measures distances to this)."""
        return np.round(np.asarray(obj.center, float), 3)

    def radius(self) -> float:
        # a hair inside the radius: the simulator's poses carry the rounding of cos/sin
        return self.params.success_radius - 1e-6

    def near_nodes(self, obj) -> np.ndarray:
        """Free lattice nodes within the success radius of the target, nearest first."""
        d = np.linalg.norm(self.lattice.positions - self.target_pos(obj), axis=1)
        near = np.flatnonzero(self.free & (d <= self.radius()))
        return near[np.argsort(d[near], kind="stable")]

    def viable(self, obj) -> bool:
        """Whether any free pose within the radius sees the target (a property of the target alone)."""
        if obj.id not in self._viable:
            self._viable[obj.id] = any(self.target_visible(int(n), yaw, obj) for n in self.near_nodes(obj) for yaw in YAWS)
        return self._viable[obj.id]

    def goal_test(self, obj):
        target, r = self.target_pos(obj), self.radius()

        def test(nodes: np.ndarray) -> Optional[tuple[int, float]]:
            d = np.linalg.norm(self.lattice.positions[nodes] - target, axis=1)
            for n in nodes[d <= r]:
                for yaw in YAWS:
                    if self.target_visible(int(n), yaw, obj):
                        return int(n), yaw
            return None

        return test

    def pick_start(self, rng: np.random.Generator, obj) -> Optional[tuple[int, float]]:
        """A free node at least `min_start_distance` from the target horizontally, and near enough
        that a detour of 40% over the straight line still fits in the step limit (less 4 turns)."""
        P = self.lattice.positions
        d = np.linalg.norm(P[:, :2] - np.asarray(obj.center, float)[:2], axis=1)
        reach = 0.6 * (self.info.step_limit - 4) * self.info.step_x
        ok = np.flatnonzero(self.free & (d >= self.params.min_start_distance) & (d <= reach))
        if len(ok) == 0:
            return None
        return int(ok[rng.integers(len(ok))]), float(YAWS[rng.integers(4)])

    def image_name(self, obj_id: int, out: Path) -> str:
        """The target image of object `obj_id`, rendered and written under `out` on first use.

        Named by a hash of its pixels: the name says nothing about the object id, the city seed or
        the scene (the task record keeps those in fields agents never receive)."""
        if obj_id not in self._images:
            from avos_plugins.citysim.render import target_image

            rgb = np.ascontiguousarray(target_image(self.city, obj_id, *IMAGE_SIZE, renderer=image_renderer()))
            digest = hashlib.sha256(repr(rgb.shape).encode() + rgb.tobytes()).hexdigest()[:16]
            name = f"target_image/{digest}.png"
            if not (out / name).exists():
                write_png(out / name, rgb)
            self._images[obj_id] = name
        return self._images[obj_id]

    def make_task(self, spec: TaskSpec, out: Path, attempt0: int) -> tuple[Optional[dict[str, Any]], Counter]:
        """The task record for `spec`, trying attempts attempt0 .. attempt0 + MAX_ATTEMPTS - 1."""
        fails: Counter = Counter()
        cands = self.candidates(spec.difficulty, spec.category)
        if not cands:
            fails["no_fitting_target"] += 1
            return None, fails
        limit = self.info.step_limit
        for attempt in range(attempt0, attempt0 + MAX_ATTEMPTS):
            rng = np.random.default_rng(derive_seed("task", self.params.seed, spec.index, attempt))
            obj = self.city.object(cands[(spec.slot + attempt) % len(cands)])
            start = self.pick_start(rng, obj)
            if start is None:
                fails["no_free_start"] += 1
                continue
            if not self.viable(obj):
                fails["target_never_visible"] += 1
                continue
            node, yaw = start
            res = shortest_path(self.lattice, node, self.blocked, self.goal_test(obj),
                                max_length=(limit - 1) * self.info.step_x)
            if res is None:
                fails["target_unreachable"] += 1
                continue
            res.actions = count_actions(self.lattice, res.nodes, yaw, res.goal_yaw)
            if res.actions > limit:
                fails["beyond_step_limit"] += 1
                continue
            twins = self.looks.get(obj.id, [])
            text = self.describe.describe(self.city, obj, spec.difficulty, twins, rng)
            image = self.image_name(obj.id, out)
            p = self.lattice.positions[node]
            rec = {
                "mission_id": str(spec.index + 1), "scene_id": spec.scene_id, "mission_grade": GRADE[spec.difficulty],
                "initial_pos": [float(p[0]), float(p[1]), float(p[2]), self.params.camera_pitch, 0.0, yaw],
                "target_pos": [float(v) for v in self.target_pos(obj)], "target_text": text,
                "target_image_path": image, "category": spec.category,
                "difficulty": spec.difficulty, "optimal_path_length": round(res.length, 3),
                "scene_seed": self.scene_seed, "distractor_ids": [int(t) for t in twins], "target_id": int(obj.id),
                "frame": "enu",
            }
            return rec, fails
        return None, fails


def run_job(args: tuple[str, int, list[TaskSpec], dict[int, int], GenParams, str]) -> tuple[list[dict], list[TaskSpec], dict]:
    """Generate the tasks of one city; return records, the specs that failed, and counters."""
    scene_id, scene_seed, specs, attempt0, params, out = args
    ctx = CityContext(scene_id, scene_seed, params)
    records, failed, fails = [], [], Counter()
    for spec in specs:
        rec, f = ctx.make_task(spec, Path(out), attempt0.get(spec.index, 0))
        fails.update(f)
        if rec is None:
            failed.append(spec)
        else:
            rec["_attempts"] = sum(f.values())
            records.append(rec)
    return records, failed, dict(fails)


def scene_records(scene_ids: list[str]) -> list[dict[str, Any]]:
    from avos_plugins.citysim.scenes import scene_info

    out = []
    for s in sorted(scene_ids, key=int):
        i = scene_info(s)
        out.append({"scene_id": s, "frame": "enu", "x_min": i.x_min, "x_max": i.x_max, "y_min": i.y_min,
                    "y_max": i.y_max, "z_min": i.z_min, "z_max": i.z_max, "x_interval": i.x_interval,
                    "z_interval": i.z_interval, "x_interval_s": i.x_interval_s, "z_interval_s": i.z_interval_s,
                    "step_x": i.step_x, "step_z": i.step_z, "step_all": i.step_limit})
    return out


def _dump(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")


def generate(size: int = 2420, seed: int = 0, out: Path | str = "cityavos_citysim", subset_only: bool = False,
             workers: int = 2, progress: bool = True, params: Optional[GenParams] = None,
             scenes: Optional[list[str]] = None) -> dict[str, Any]:
    """Generate a benchmark into `out`; returns the generation report (also written to the folder).

    `scenes` keeps only the planned tasks of those scenes (quick looks and tests; the
    distributions are then those of the kept tasks).
    """
    out = Path(out)
    if out.exists() and any(out.iterdir()):
        raise AvosError(f"output folder {out} is not empty; pick a new folder (generation never overwrites)")
    params = params or default_params(seed)
    full = plan(size, seed)
    subset = stratified_subset(full, seed=seed)
    n_cities = Counter()
    for s in full:
        n_cities[s.scene_id] = max(n_cities[s.scene_id], s.city + 1)
    if scenes:
        keep = {str(x) for x in scenes}
        full = [x for x in full if x.scene_id in keep]
        subset = [x for x in subset if x.scene_id in keep]
    specs = subset if subset_only else full
    if not specs:
        raise AvosError(f"no planned task in scene(s) {scenes}; citysim scenes: 1..6")
    out.mkdir(parents=True, exist_ok=True)

    records: dict[int, dict] = {}
    fails: Counter = Counter()
    regenerated = 0
    attempt0: dict[int, int] = {}
    hops: Counter = Counter()
    chains = {s.index: fallbacks(s, n_cities) for s in specs}
    todo = list(specs)
    # spawn, not fork: the parent may already hold Open3D / Embree state that must not be copied
    pool_cm = _InlinePool() if workers <= 1 else cf.ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"))
    with _Progress(progress, len(specs)) as bar, pool_cm as pool:
        while todo:
            jobs: dict[tuple[str, int], list[TaskSpec]] = {}
            for s in todo:
                jobs.setdefault((s.scene_id, s.scene_seed), []).append(s)
            # largest jobs first keeps both processes busy to the end
            order = sorted(jobs, key=lambda k: (-len(jobs[k]), k))
            futs = [pool.submit(run_job, (k[0], k[1], jobs[k], attempt0, params, str(out))) for k in order]
            todo = []
            for f in cf.as_completed(futs):
                recs, failed, fl = f.result()
                fails.update(fl)
                for r in recs:
                    idx = int(r["mission_id"]) - 1
                    if r.pop("_attempts") > 0 or idx in attempt0:
                        regenerated += 1
                    records[idx] = r
                bar(len(recs))
                # a task that failed in one city moves along its fallback chain (plan.fallbacks)
                for s in failed:
                    chain = chains[s.index]
                    if hops[s.index] >= len(chain):
                        raise AvosError(f"could not generate task {s.index + 1} ({s.difficulty} {s.category}) in any "
                                        f"of {len(chain) + 1} cities; failures so far: {dict(fails)}")
                    scene, city = chain[hops[s.index]]
                    hops[s.index] += 1
                    attempt0[s.index] = attempt0.get(s.index, 0) + MAX_ATTEMPTS
                    todo.append(replace(s, scene_id=scene, city=city, scene_seed=derive_seed("city", seed, scene, city)))
    used = sorted({r["scene_id"] for r in records.values()}, key=int)
    _dump(out / "scenes.json", scene_records(used))
    subset_ids = {s.index for s in subset}
    files = {}
    if not subset_only:
        files[f"target_information_{len(full)}.json"] = [records[i] for i in sorted(records)]
    files[f"target_information_{len(subset)}.json"] = [records[i] for i in sorted(records) if i in subset_ids]
    for name, recs in files.items():
        _dump(out / name, recs)
    # records arrive in completion order, which varies between runs: everything written is sorted
    ordered = [records[i] for i in sorted(records)]
    report = {
        "generator_version": GENERATOR_VERSION, "files_version": FILES_VERSION, "size": size, "seed": seed,
        "subset_only": subset_only,
        "scenes": sorted(scenes) if scenes else "all",
        "subset_fraction": SUBSET_FRACTION, "params": params.__dict__, "n_tasks": len(records),
        "regenerated": regenerated, "moved_to_another_city": sum(1 for v in hops.values() if v),
        "failed_attempts": dict(sorted(fails.items())),
        "files": sorted(files), "difficulty": _counts(ordered, "difficulty", DIFFICULTIES),
        "category": _counts(ordered, "category", CATEGORIES),
        "scene": _counts(ordered, "scene_id", sorted({r["scene_id"] for r in ordered}, key=int)),
        "optimal_path_length_mean": round(float(np.mean([r["optimal_path_length"] for r in ordered])), 3),
    }
    _dump(out / "generation_report.json", report)
    return report


def _counts(records: list[dict], key: str, order) -> dict[str, int]:
    c = Counter(r[key] for r in records)
    return {k: c[k] for k in order if c[k]}


class _Progress:
    """A rich progress bar over generated tasks (silent when disabled)."""

    def __init__(self, enabled: bool, total: int):
        self.enabled, self.total, self.bar = enabled, total, None

    def __enter__(self):
        if not self.enabled:
            return lambda n: None
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self.bar = Progress(TextColumn("generating citysim tasks"), BarColumn(), MofNCompleteColumn(),
                            TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True))
        self.bar.start()
        tid = self.bar.add_task("gen", total=self.total)
        return lambda n: self.bar.update(tid, advance=n)

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.stop()


class _InlinePool:
    """The executor interface, running each job at submit time (one worker: no process start-up)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def submit(self, fn, *args):
        f: cf.Future = cf.Future()
        f.set_result(fn(*args))
        return f
