"""CityAVOS task files: one loader for the published files and avos-generated ones, and filters.

A task file is a JSON list of tasks with the published fields (``mission_id``, ``scene_id``,
``mission_grade``, ``initial_pos`` = [x, y, z, pitch, roll, yaw], ``target_pos``,
``target_text``, ``target_image_path``) and optional avos fields (``category``,
``difficulty``, ``optimal_path_length``, ``scene_seed``, ``distractor_ids``, ``frame``).
Scene records (bounds, steps, cell sizes) come from a scenes file: a JSON list in the
published layout (record i is scene i+1) or records carrying their own ``scene_id``.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Optional

from avos_core.errors import AvosError
from avos_core.frames import ned_to_enu, ned_yaw_to_enu
from avos_core.types import CATEGORIES, DIFFICULTIES, Pose, SceneInfo, Task

GRADES = {"1": "easy", "2": "medium", "3": "hard"}
REQUIRED = ("mission_id", "scene_id", "mission_grade", "initial_pos", "target_pos", "target_text", "target_image_path")
OPTIONAL = ("category", "difficulty", "optimal_path_length", "scene_seed", "distractor_ids", "frame", "scene_spec")
FRAMES = ("airsim_ned", "enu")
SCENE_KEYS = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max", "step_x", "step_z")


@dataclass
class TaskFile:
    """Loaded tasks plus what the loader noticed (never silently fixed)."""

    path: Path
    tasks: list[Task]
    scenes: dict[str, SceneInfo]
    issues: list[str] = field(default_factory=list)


def _read_json(path: Path, what: str) -> Any:
    if not path.is_file():
        raise AvosError(f"{what} not found: {path}")
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise AvosError(f"{what} {path} is not valid JSON: line {exc.lineno} column {exc.colno}: {exc.msg}") from None


def load_scenes(path: Path) -> dict[str, SceneInfo]:
    data = _read_json(path, "scenes file")
    if isinstance(data, dict):
        data = data.get("scenes", data)
    if not isinstance(data, list):
        raise AvosError(f"scenes file {path}: expected a JSON list of scene records")
    out: dict[str, SceneInfo] = {}
    for i, rec in enumerate(data):
        if not isinstance(rec, dict):
            raise AvosError(f"scenes file {path}: record {i} is not an object")
        missing = [k for k in SCENE_KEYS if k not in rec]
        if missing:
            raise AvosError(f"scenes file {path}: record {i} lacks field(s) {', '.join(missing)}")
        sid = str(rec.get("scene_id", i + 1))
        try:
            out[sid] = SceneInfo(
                scene_id=sid,
                **{k: float(rec[k]) for k in ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max", "step_x", "step_z")},
                step_limit=int(rec.get("step_all", 40)),
                x_interval=float(rec.get("x_interval", 5)),
                z_interval=float(rec.get("z_interval", 5)),
                x_interval_s=float(rec.get("x_interval_s", 1)),
                z_interval_s=float(rec.get("z_interval_s", 1)),
            )
        except (TypeError, ValueError) as exc:
            raise AvosError(f"scenes file {path}: record {i}: {exc}") from None
    return out


def _number_list(rec: dict, key: str, n: int, where: str) -> list[float]:
    v = rec.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise AvosError(f"{where}: field {key!r} must be a list of {n} numbers, got {v!r}")
    try:
        return [float(x) for x in v]
    except (TypeError, ValueError):
        raise AvosError(f"{where}: field {key!r} must hold numbers, got {v!r}") from None


def parse_task(rec: Any, index: int, path: Path, scenes: dict[str, SceneInfo], image_root: Path,
               default_frame: str, yaw_units: str) -> Task:
    where = f"task file {path}: task #{index}"
    if not isinstance(rec, dict):
        raise AvosError(f"{where} is not an object")
    missing = [k for k in REQUIRED if k not in rec]
    if missing:
        raise AvosError(f"{where} (mission_id={rec.get('mission_id')!r}) lacks field(s) {', '.join(missing)}")
    unknown = sorted(set(rec) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        raise AvosError(f"{where}: unknown field(s) {', '.join(unknown)}; valid: {', '.join(REQUIRED + OPTIONAL)}")
    grade = str(rec["mission_grade"])
    difficulty = str(rec.get("difficulty") or GRADES.get(grade, ""))
    if difficulty not in DIFFICULTIES:
        raise AvosError(f"{where}: mission_grade {grade!r} is not one of 1, 2, 3 (easy, medium, hard)")
    category = rec.get("category")
    if category is not None and category not in CATEGORIES:
        raise AvosError(f"{where}: category {category!r}; valid: {', '.join(CATEGORIES)}")
    frame = str(rec.get("frame", default_frame))
    if frame not in FRAMES:
        raise AvosError(f"{where}: frame {frame!r}; valid: {', '.join(FRAMES)}")
    ip = _number_list(rec, "initial_pos", 6, where)
    tp = _number_list(rec, "target_pos", 3, where)
    yaw = ip[5] if yaw_units == "degrees" else float(__import__("math").degrees(ip[5]))
    if frame == "airsim_ned":
        start = Pose(*ned_to_enu(*ip[:3]), yaw=ned_yaw_to_enu(yaw), pitch=ip[3])
        target = ned_to_enu(*tp)
    else:
        start = Pose(ip[0], ip[1], ip[2], yaw=yaw, pitch=ip[3])
        target = (tp[0], tp[1], tp[2])
    sid = str(rec["scene_id"])
    scene = scenes.get(sid) or SceneInfo(sid, float("nan"), float("nan"), float("nan"), float("nan"), float("nan"), float("nan"))
    img = Path(str(rec["target_image_path"]))
    if not img.is_absolute():
        parts = img.parts
        # the published files say data/target_image/SceneK/NAME.png; the images sit in target_image/
        if parts[:1] == ("data",):
            img = Path(*parts[1:])
        img = image_root / img
    opl = rec.get("optimal_path_length")
    extras = {k: rec[k] for k in ("scene_seed", "distractor_ids", "scene_spec") if k in rec}
    extras["mission_grade"] = grade
    extras["frame"] = frame
    extras["raw_yaw"] = ip[5]
    return Task(
        id=str(rec["mission_id"]), scene=scene, difficulty=difficulty, target_image_path=str(img),
        target_text=str(rec["target_text"]), target_position=target, start_pose=start, category=category,
        optimal_path_length=None if opl is None else float(opl), source=str(path), extras=extras,
    )


def load_task_file(path: str | Path, scenes_path: str | Path | None = None, image_root: str | Path | None = None,
                   frame: Optional[str] = None, yaw_units: str = "degrees") -> TaskFile:
    """Load a task file. Defaults: scenes.json and images next to the file; frame from the file
    (``frame`` field) else AirSim NED, as published."""
    p = Path(path)
    data = _read_json(p, "task file")
    if not isinstance(data, list):
        raise AvosError(f"task file {p}: expected a JSON list of tasks, got {type(data).__name__}")
    if yaw_units not in ("degrees", "radians"):
        raise AvosError(f"yaw_units {yaw_units!r}; valid: degrees, radians")
    sp = Path(scenes_path) if scenes_path else p.parent / "scenes.json"
    scenes = load_scenes(sp) if sp.exists() else {}
    root = Path(image_root) if image_root else p.parent
    tasks = [parse_task(r, i, p, scenes, root, frame or "airsim_ned", yaw_units) for i, r in enumerate(data)]
    seen: set[str] = set()
    for t in tasks:
        if t.id in seen:
            raise AvosError(f"task file {p}: duplicate mission_id {t.id!r}")
        seen.add(t.id)
    return TaskFile(p, tasks, scenes)


def filter_tasks(tasks: Iterable[Task], limit: Optional[int] = None, difficulty: Iterable[str] = (),
                 category: Iterable[str] = (), scene: Iterable[str] = (), ids: Iterable[str] = ()) -> list[Task]:
    """Apply the dataset filters (each an allow-list; empty = all), then the limit."""
    diffs, cats, scenes, idset = set(difficulty), set(category), set(scene), set(ids)
    bad = diffs - set(DIFFICULTIES)
    if bad:
        raise AvosError(f"dataset.difficulty has {sorted(bad)}; valid: {', '.join(DIFFICULTIES)}")
    bad = cats - set(CATEGORIES)
    if bad:
        raise AvosError(f"dataset.category has {sorted(bad)}; valid: {', '.join(CATEGORIES)}")
    out = [
        t for t in tasks
        if (not diffs or t.difficulty in diffs) and (not cats or t.category in cats)
        and (not scenes or t.scene.scene_id in scenes) and (not idset or t.id in idset)
    ]
    if idset:
        missing = idset - {t.id for t in out}
        if missing:
            raise AvosError(f"dataset.ids: no task with id(s) {sorted(missing)[:10]}")
    if limit is not None:
        if limit < 0:
            raise AvosError("dataset.limit must be >= 0")
        out = out[:limit]
    return out
