"""The task-file audit: every defect known in the published CityAVOS files, reported, never fixed.

`validate_task_file` checks any task file avos can load (the published ones, generated ones,
a user's own) against the paper's distribution and the defects docs/benchmark.md lists; the
``cityavos`` dataset's `report` and ``avos-dataset validate`` are built on it.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Optional

import numpy as np

from avos_core.images import sniff_format
from avos_core.tasks import GRADES, load_task_file
from avos_core.types import CATEGORIES

DEGREE_YAWS = (0.0, 90.0, -90.0, 180.0, -180.0, 270.0, -270.0)


@dataclass
class Finding:
    """One defect of a task file: a short code, a one-line message and the tasks concerned."""

    code: str  # radian_yaw, grade_counts, category_counts, scene_without_record, missing_image, image_format, scene_frame, target_out_of_reach
    message: str
    task_ids: list[str] = field(default_factory=list)


@dataclass
class ValidationReport:
    """What `validate_task_file` found; the file itself is left as it is."""

    path: str
    n_tasks: int
    grade_counts: dict[str, int]
    category_counts: dict[str, int]
    findings: list[Finding] = field(default_factory=list)

    def codes(self) -> set[str]:
        return {f.code for f in self.findings}

    def by_code(self, code: str) -> list[Finding]:
        return [f for f in self.findings if f.code == code]

    def to_dict(self) -> dict[str, Any]:
        return {"path": self.path, "n_tasks": self.n_tasks, "grade_counts": self.grade_counts,
                "category_counts": self.category_counts,
                "findings": [{"code": f.code, "message": f.message, "n_tasks": len(f.task_ids),
                              "task_ids": f.task_ids[:20]} for f in self.findings]}

    def format(self) -> str:
        grades = "/".join(str(self.grade_counts.get(g, 0)) for g in GRADES)
        lines = [f"{self.path}: {self.n_tasks} tasks; grades easy/medium/hard = {grades}"]
        if self.category_counts:
            lines.append("  categories: " + ", ".join(f"{k} {v}" for k, v in self.category_counts.items()))
        if not self.findings:
            lines.append("  no defects found")
        for f in self.findings:
            lines.append(f"  [{f.code}] {f.message}")
        return "\n".join(lines)


def count_check(code: str, what: str, counts: dict[str, int], expected: dict[str, int], n: int) -> Optional[Finding]:
    """Compare counts with the paper's, scaled to `n` tasks.

    A file of the paper's full size must match exactly. A smaller file is taken as a random
    subset, as the paper describes its 605-task set: a count is flagged when it lies more than
    three standard deviations (hypergeometric) from the scaled paper count.
    """
    total = sum(expected.values())
    bad = []
    for k, e in expected.items():
        got = counts.get(k, 0)
        if n == total:
            off = got != e
        else:
            p = e / total
            sd = (n * p * (1 - p) * (total - n) / max(total - 1, 1)) ** 0.5 if total > n else 0.0
            off = abs(got - n * p) > 3 * sd + 0.5
        if off:
            bad.append(k)
    if not bad:
        return None
    scale = "" if n == total else f" scaled to {n} tasks"
    exp = "/".join(f"{e * n / total:.0f}" for e in expected.values())
    got = "/".join(str(counts.get(k, 0)) for k in expected)
    return Finding(code, f"{what} counts {'/'.join(expected)} = {got} differ from the paper's {exp}{scale} "
                         f"(off: {', '.join(bad)})")


def _fits(lo: np.ndarray, hi: np.ndarray, pts: np.ndarray, tol: float) -> bool:
    return bool(len(pts)) and bool(np.all(pts >= lo - tol) and np.all(pts <= hi + tol))


def validate_task_file(path: str | Path, scenes_path: str | Path | None = None, image_root: str | Path | None = None,
                       expected_grades: Optional[dict[str, int]] = None,
                       expected_categories: Optional[dict[str, int]] = None, tolerance: float = 1.0,
                       success_radius: float = 20.0, only_ids: Optional[Iterable[str]] = None,
                       label: Optional[str] = None) -> ValidationReport:
    """Check a task file for the defects known in the published CityAVOS files (see docs/benchmark.md).

    `only_ids` checks a subset of the file's tasks. Raises AvosError when the file cannot be
    loaded at all; everything else becomes a Finding.
    """
    tf = load_task_file(path, scenes_path, image_root)
    raw = json.loads(Path(path).read_text(encoding="utf-8"))
    if only_ids is not None:
        keep = {str(i) for i in only_ids}
        raw = [r for r, t in zip(raw, tf.tasks) if t.id in keep]
        tf.tasks = [t for t in tf.tasks if t.id in keep]
    grades = {g: sum(1 for t in tf.tasks if t.extras["mission_grade"] == g) for g in GRADES}
    cats = {c: sum(1 for t in tf.tasks if t.category == c) for c in CATEGORIES} if any(t.category for t in tf.tasks) else {}
    rep = ValidationReport(label or str(path), len(tf.tasks), grades, cats)
    add = rep.findings.append

    rad = [(t.id, t.extras["raw_yaw"]) for t in tf.tasks
           if float(t.extras["raw_yaw"]) not in DEGREE_YAWS and abs(float(t.extras["raw_yaw"])) <= 2 * np.pi + 1e-3
           and not float(t.extras["raw_yaw"]).is_integer()]
    if rad:
        vals = sorted({round(v, 3) for _, v in rad})
        add(Finding("radian_yaw", f"{len(rad)} tasks have start yaws that look like radians ({', '.join(map(str, vals))}); "
                                  f"the loader reads them as degrees (first: mission_id {rad[0][0]})", [i for i, _ in rad]))
    if expected_grades:
        f = count_check("grade_counts", "grade", grades, expected_grades, len(tf.tasks))
        if f:
            add(f)
    if expected_categories and cats:
        f = count_check("category_counts", "category", cats, expected_categories, len(tf.tasks))
        if f:
            add(f)

    orphans: dict[str, list[str]] = {}
    for t in tf.tasks:
        if t.scene.scene_id not in tf.scenes:
            orphans.setdefault(t.scene.scene_id, []).append(t.id)
    if orphans:
        parts = ", ".join(f"scene {s} ({len(v)} tasks)" for s, v in sorted(orphans.items()))
        add(Finding("scene_without_record", f"{parts} have no scene record (no bounds or step sizes)",
                    [i for v in orphans.values() for i in v]))

    by_image: dict[str, list[str]] = {}
    for t in tf.tasks:
        by_image.setdefault(t.target_image_path, []).append(t.id)
    missing = sorted(p for p in by_image if not Path(p).is_file())
    if missing:
        folders = sorted({Path(p).parent.name for p in missing})
        add(Finding("missing_image", f"{len(missing)} referenced target images are missing ({sum(len(by_image[p]) for p in missing)} "
                                     f"tasks; folders {', '.join(folders)}; first: {missing[0]})",
                    [i for p in missing for i in by_image[p]]))
    suffix_fmt = {".png": "png", ".jpg": "jpeg", ".jpeg": "jpeg", ".bmp": "bmp", ".gif": "gif", ".webp": "webp"}
    wrong: dict[tuple[str, str], list[str]] = {}
    for p in by_image:
        if p in missing:
            continue
        named, actual = suffix_fmt.get(Path(p).suffix.lower()), sniff_format(p)
        if named != actual:
            wrong.setdefault((Path(p).suffix.lower() or "(none)", actual or "unknown"), []).append(p)
    for (suffix, actual), paths in sorted(wrong.items()):
        add(Finding("image_format", f"{len(paths)} of {len(by_image) - len(missing)} target images named {suffix} are "
                                    f"{actual} by content (first: {paths[0]})", [i for p in paths for i in by_image[p]]))

    # Scene records and task positions must share a frame; try the record as written and with y
    # and z negated (the flip some UE5 projects apply) against the positions as written in the file.
    pos = {}
    for rec, t in zip(raw, tf.tasks):
        pos.setdefault(t.scene.scene_id, ([], []))
        pos[t.scene.scene_id][0].append([float(v) for v in rec["initial_pos"][:3]])
        pos[t.scene.scene_id][1].append([float(v) for v in rec["target_pos"][:3]])
    flip = np.array([1.0, -1.0, -1.0])
    fits: dict[str, str] = {}
    for sid, (starts, _) in sorted(pos.items()):
        sc = tf.scenes.get(sid)
        if sc is None:
            continue
        P = np.array(starts)
        if _fits(sc.bounds_min, sc.bounds_max, P, tolerance):
            fits[sid] = "as written"
        else:
            lo, hi = np.minimum(sc.bounds_min * flip, sc.bounds_max * flip), np.maximum(sc.bounds_min * flip, sc.bounds_max * flip)
            fits[sid] = "with y and z negated" if _fits(lo, hi, P, tolerance) else "in neither frame"
    odd = {s: how for s, how in fits.items() if how != "as written"}
    if odd:
        desc = "; ".join(f"record {s} fits {how}" for s, how in sorted(fits.items()))
        frame = tf.tasks[0].extras["frame"] if tf.tasks else "?"
        add(Finding("scene_frame", f"scene records are not in the task file's frame ({frame}): {desc}",
                    [t.id for t in tf.tasks if t.scene.scene_id in odd]))
    # A target farther than the success radius from the flyable box cannot be reached at all.
    far: list[str] = []
    for sid, (_, targets) in sorted(pos.items()):
        sc = tf.scenes.get(sid)
        if sc is None or fits.get(sid) == "in neither frame":
            continue
        m = flip if fits[sid] == "with y and z negated" else np.ones(3)
        lo, hi = np.minimum(sc.bounds_min * m, sc.bounds_max * m), np.maximum(sc.bounds_min * m, sc.bounds_max * m)
        T = np.array(targets)
        gap = np.linalg.norm(np.maximum(0.0, np.maximum(lo - T, T - hi)), axis=1)
        far += [t.id for t, g in zip([t for t in tf.tasks if t.scene.scene_id == sid], gap) if g > success_radius]
    if far:
        add(Finding("target_out_of_reach", f"{len(far)} tasks have their target more than {success_radius:g} m outside "
                                           f"the scene record's bounds (first: mission_id {far[0]})", far))
    tf.issues[:] = [f.message for f in rep.findings]
    return rep
