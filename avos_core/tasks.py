"""CityAVOS task files: one loader for the published files and avos-generated ones, and filters.

A task file is a JSON list of tasks with the published fields (``mission_id``, ``scene_id``,
``mission_grade``, ``initial_pos`` = [x, y, z, pitch, roll, yaw], ``target_pos``,
``target_text``, ``target_image_path``) and optional avos fields (``category``,
``difficulty``, ``optimal_path_length``, ``scene_seed``, ``distractor_ids``, ``target_id``,
``frame``). `validate_task_file` reports what is wrong with a file without changing anything.
Scene records (bounds, steps, cell sizes) come from a scenes file: a JSON list in the
published layout (record i is scene i+1) or records carrying their own ``scene_id``.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Optional

import numpy as np

from avos_core.errors import AvosError
from avos_core.frames import ned_to_enu, ned_yaw_to_enu
from avos_core.types import CATEGORIES, Pose, SceneInfo, Task

GRADES = {"1": "easy", "2": "medium", "3": "hard"}
REQUIRED = ("mission_id", "scene_id", "mission_grade", "initial_pos", "target_pos", "target_text", "target_image_path")
OPTIONAL = ("category", "difficulty", "optimal_path_length", "scene_seed", "distractor_ids", "target_id", "frame",
            "scene_spec")
FRAMES = ("airsim_ned", "enu")
STRING_FIELDS = ("mission_id", "scene_id", "mission_grade", "target_text", "target_image_path")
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
        problem = scene_record_problem(rec)
        if problem:
            raise AvosError(f"scenes file {path}: record {i}: {problem}")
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


def scene_record_problem(rec: dict) -> Optional[str]:
    """Why a scene record's bounds and steps are unusable (not finite numbers, a step not above 0); None when fine."""
    bad = [k for k in SCENE_KEYS if _finite(rec[k]) is None]
    if bad:
        return f"field(s) {', '.join(bad)} must be finite numbers, got {', '.join(repr(rec[k]) for k in bad)}"
    flat = [k for k in ("step_x", "step_z") if float(rec[k]) <= 0]
    if flat:
        return f"field(s) {', '.join(flat)} must be > 0 (metres), got {', '.join(repr(rec[k]) for k in flat)}"
    return None


def _finite(x: Any) -> Optional[float]:
    """`x` as a float when it is a finite JSON number, else None (true/false and "5" are not numbers)."""
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    try:
        v = float(x)
    except OverflowError:
        return None
    return v if math.isfinite(v) else None


def _number_list(rec: dict, key: str, n: int, where: str, names: tuple[str, ...] = ()) -> list[float]:
    v = rec.get(key)
    if not isinstance(v, list) or len(v) != n:
        raise AvosError(f"{where}: field {key!r} must be a list of {n} numbers, got {v!r}")
    out = [_finite(x) for x in v]
    for i, (x, f) in enumerate(zip(v, out)):
        if f is None:
            part = f"{key}[{i}]" + (f" ({names[i]})" if names else "")
            raise AvosError(f"{where}: field {part} must be a finite number, got {x!r}")
    return out  # type: ignore[return-value]


def _check_types(rec: dict, where: str) -> None:
    """Wrong JSON types fail here, not later as a misread value (123 as a text, 2 as grade "2")."""
    for k in STRING_FIELDS:
        if not isinstance(rec[k], str) or not rec[k].strip():
            raise AvosError(f"{where}: field {k!r} must be a non-empty string, got {rec[k]!r}")
    opl = rec.get("optimal_path_length")
    if opl is not None and (_finite(opl) is None or opl < 0):
        raise AvosError(f"{where}: field 'optimal_path_length' must be a finite number >= 0 or null, got {opl!r}")
    for k in ("scene_seed", "target_id"):
        v = rec.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int)):
            raise AvosError(f"{where}: field {k!r} must be an integer or null, got {v!r}")
    d = rec.get("distractor_ids")
    if d is not None and (not isinstance(d, list) or any(isinstance(x, bool) or not isinstance(x, int) for x in d)):
        raise AvosError(f"{where}: field 'distractor_ids' must be a list of integers, got {d!r}")


def parse_task(rec: Any, index: int, path: Path, scenes: dict[str, SceneInfo], image_root: Path,
               default_frame: str, yaw_units: str) -> Task:
    where = f"task file {path}: entry {index} (0-based)"
    if not isinstance(rec, dict):
        raise AvosError(f"{where} is not an object")
    where += f", mission_id {rec.get('mission_id')!r}"
    missing = [k for k in REQUIRED if k not in rec]
    if missing:
        raise AvosError(f"{where} lacks field(s) {', '.join(missing)}")
    unknown = sorted(set(rec) - set(REQUIRED) - set(OPTIONAL))
    if unknown:
        raise AvosError(f"{where}: unknown field(s) {', '.join(unknown)}; valid: {', '.join(REQUIRED + OPTIONAL)}")
    grade = rec["mission_grade"]
    if not isinstance(grade, str) or grade not in GRADES:
        raise AvosError(f"{where}: mission_grade {grade!r} is not one of 1, 2, 3 (easy, medium, hard), "
                        f"written as JSON strings (\"1\")")
    _check_types(rec, where)
    difficulty = str(rec.get("difficulty") or GRADES[grade])
    if difficulty != GRADES[grade]:
        raise AvosError(f"{where}: difficulty {difficulty!r} contradicts mission_grade {grade!r} ({GRADES[grade]})")
    category = rec.get("category")
    if category is not None and category not in CATEGORIES:
        raise AvosError(f"{where}: category {category!r}; valid: {', '.join(CATEGORIES)}")
    frame = str(rec.get("frame", default_frame))
    if frame not in FRAMES:
        raise AvosError(f"{where}: frame {frame!r}; valid: {', '.join(FRAMES)}")
    ip = _number_list(rec, "initial_pos", 6, where, ("x", "y", "z", "pitch", "roll", "yaw"))
    tp = _number_list(rec, "target_pos", 3, where, ("x", "y", "z"))
    yaw = ip[5] if yaw_units == "degrees" else math.degrees(ip[5])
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
    extras = {k: rec[k] for k in ("scene_seed", "distractor_ids", "target_id", "scene_spec") if k in rec}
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
    if not data:
        raise AvosError(f"task file {p} holds no tasks (an empty list)")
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
                 category: Iterable[str] = (), scene: Iterable[str] = (), ids: Iterable[str] = (),
                 sample: Optional[int] = None, sample_seed: int = 0) -> list[Task]:
    """Apply the dataset filters (each an allow-list; empty = all), then the sample, then the limit."""
    from avos_core.config import DatasetConfig
    from avos_core.interfaces import check_choices

    # a run checked these with its config already; a direct caller gets the same checks and messages
    check_choices(DatasetConfig(limit=limit, difficulty=list(difficulty), category=list(category), sample=sample,
                                sample_seed=sample_seed), "dataset")
    tasks = list(tasks)
    diffs, cats, scenes, idset = set(difficulty), set(category), set(scene), set(ids)
    out = [
        t for t in tasks
        if (not diffs or t.difficulty in diffs) and (not cats or t.category in cats)
        and (not scenes or t.scene.scene_id in scenes) and (not idset or t.id in idset)
    ]
    if idset:
        missing = idset - {t.id for t in out}
        if missing:
            raise AvosError(f"dataset.ids: no task with id(s) {sorted(missing)[:10]}")
    if sample is not None:
        out = stratified_sample(out, sample, sample_seed)
    if limit is not None:
        out = out[:limit]
    if not out:
        # an empty run would print an empty table and exit 0, which reads as "nothing failed"
        if not tasks:
            raise AvosError("the dataset holds no tasks")
        used = [f"dataset.{k}={v}" for k, v in (("difficulty", sorted(diffs)), ("category", sorted(cats)),
                                                  ("scene", sorted(scenes)), ("ids", sorted(idset)[:10]),
                                                  ("sample", sample), ("limit", limit)) if v not in (None, [])]
        raise AvosError(f"the dataset filters {', '.join(used)} select 0 of the dataset's {len(tasks)} tasks")
    return out


def stratified_sample(tasks: list[Task], n: int, seed: int) -> list[Task]:
    """`n` tasks drawn at random within each difficulty, in proportion to the difficulties' shares
    (largest remainders), kept in their original order; the same seed gives the same draw."""
    if not 0 <= n <= len(tasks):
        raise AvosError(f"dataset.sample must be between 0 and the {len(tasks)} tasks the other filters keep, got {n}")
    groups: dict[str, list[int]] = {}
    for i, t in enumerate(tasks):
        groups.setdefault(t.difficulty, []).append(i)
    names = sorted(groups)
    share = np.array([n * len(groups[d]) / len(tasks) for d in names]) if tasks else np.zeros(0)
    take = np.floor(share).astype(int)
    take[np.argsort(-(share - take), kind="stable")[: n - int(take.sum())]] += 1
    rng = np.random.default_rng(seed)
    keep = sorted(i for d, k in zip(names, take) for i in rng.choice(groups[d], size=int(k), replace=False))
    return [tasks[i] for i in keep]


# The paper's published distribution of its 2,420 tasks (difficulty table and category figure).
PAPER_GRADE_COUNTS = {"1": 1320, "2": 720, "3": 380}
PAPER_CATEGORY_COUNTS = {"building": 620, "vehicle": 280, "shop": 300, "billboard": 340, "sign": 320, "facility": 560}
