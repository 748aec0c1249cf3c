"""The task mix of a generated benchmark, decided before any city is built or frame rendered.

The plan fixes, for every task index, its difficulty, category, scene and city (scene seed);
the generator then only picks a target and a start pose inside that city. Distributions are
therefore exact by construction: the paper's counts (difficulty 1320/720/380; categories
620/280/300/340/320/560) for 2420 tasks, scaled by largest remainders for other sizes.
"""
from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass

import numpy as np

from avos_core.errors import AvosError
from avos_core.tasks import PAPER_CATEGORY_COUNTS, PAPER_GRADE_COUNTS
from avos_core.types import CATEGORIES, DIFFICULTIES

from avos_plugins.citysim.scenes import SCENES

GENERATOR_VERSION = "1"  # bump when generated files change for the same parameters (it keys the cache and seeds the plan)
# bump when the files change but the plan does not (keys the cache only). 2: target images are
# named by a hash of their pixels (they were named by scene, city seed and object id)
FILES_VERSION = "2"
PAPER_DIFFICULTY_COUNTS = {d: PAPER_GRADE_COUNTS[g] for d, g in zip(DIFFICULTIES, ("1", "2", "3"))}
SMALL_SCENE_M2 = 50_000.0  # the paper's rule: easy tasks in small scenes, medium and hard in large ones
# Tasks drawn from one generated city (one scene seed): 2420 tasks use 12 cities, two per scene.
# Building a large city takes seconds, so few cities keep generation and episodes fast.
TASKS_PER_CITY = 200
SUBSET_FRACTION = 0.25  # the paper's 605 of 2420
# The paper gives the two distributions, not their joint table. A medium target must be unique in a
# large scene, and citysim's vehicles, facilities and ads come in few looks (a large scene has a
# handful of unique ones), so the table weights those three medium cells down; the margins stay exact.
JOINT_WEIGHTS = {("medium", "vehicle"): 0.3, ("medium", "billboard"): 0.3, ("medium", "facility"): 0.3}


@dataclass(frozen=True)
class TaskSpec:
    """What the plan fixes for one task."""

    index: int  # 0-based; mission_id = index + 1
    difficulty: str
    category: str
    scene_id: str
    city: int  # the city's number within its scene
    scene_seed: int  # seed of build_city(scene_id, scene_seed)
    slot: int  # this task's rank among the plan's tasks of the same city, difficulty and category


def derive_seed(*parts: object) -> int:
    """A 31-bit seed that depends only on the parts (stable across processes and Python versions)."""
    digest = hashlib.sha256(":".join(map(str, parts)).encode()).digest()
    return int.from_bytes(digest[:4], "little") & 0x7FFFFFFF


def scaled_counts(counts: dict[str, int], n: int) -> dict[str, int]:
    """`counts` scaled to total `n` by largest remainders (ties broken by the key order)."""
    total = sum(counts.values())
    exact = {k: v * n / total for k, v in counts.items()}
    out = {k: int(np.floor(x)) for k, x in exact.items()}
    order = sorted(counts, key=lambda k: (-(exact[k] - out[k]), list(counts).index(k)))
    for k in order[: n - sum(out.values())]:
        out[k] += 1
    return out


def joint_counts(rows: dict[str, int], cols: dict[str, int],
                 weights: dict[tuple[str, str], float] | None = None) -> dict[tuple[str, str], int]:
    """An integer table with the given row and column sums, close to the weighted product.

    The real-valued table is the product rows x cols / n with each cell scaled by its weight
    (default 1), fitted back to both margins by iterative proportional fitting. Cells start at
    its floor; the remaining units go to the cells with the largest remainders whose row and
    column both still lack units, then to any such pair.
    """
    n = sum(rows.values())
    if n != sum(cols.values()):
        raise AvosError(f"joint_counts: row total {n} != column total {sum(cols.values())}")
    w = weights or {}
    exact = {(r, c): rows[r] * cols[c] / n * w.get((r, c), 1.0) if n else 0.0 for r in rows for c in cols}
    for _ in range(200 if w else 0):
        for r in rows:
            tot = sum(exact[r, c] for c in cols)
            for c in cols:
                exact[r, c] *= rows[r] / tot if tot else 0.0
        for c in cols:
            tot = sum(exact[r, c] for r in rows)
            for r in rows:
                exact[r, c] *= cols[c] / tot if tot else 0.0
    table = {k: int(np.floor(v + 1e-9)) for k, v in exact.items()}
    rdef = {r: rows[r] - sum(table[r, c] for c in cols) for r in rows}
    cdef = {c: cols[c] - sum(table[r, c] for r in rows) for c in cols}
    for (r, c) in sorted(exact, key=lambda k: -(exact[k] - table[k])):
        if rdef[r] > 0 and cdef[c] > 0:
            table[r, c] += 1
            rdef[r] -= 1
            cdef[c] -= 1
    for r in rows:
        for c in cols:
            while rdef[r] > 0 and cdef[c] > 0:
                table[r, c] += 1
                rdef[r] -= 1
                cdef[c] -= 1
    return table


def scenes_for(difficulty: str) -> list[str]:
    small = difficulty == "easy"
    return sorted(s for s, spec in SCENES.items() if (spec.area_m2 < SMALL_SCENE_M2) == small)


def plan(size: int = 2420, seed: int = 0) -> list[TaskSpec]:
    """Every task's difficulty, category, scene and city; deterministic in (size, seed)."""
    if size < len(DIFFICULTIES) * len(CATEGORIES):
        raise AvosError(f"benchmark size {size} is too small; use at least {len(DIFFICULTIES) * len(CATEGORIES)} "
                        "(so that every difficulty and every category gets a task)")
    diffs = scaled_counts(PAPER_DIFFICULTY_COUNTS, size)
    cats = scaled_counts(PAPER_CATEGORY_COUNTS, size)
    table = joint_counts(diffs, cats, JOINT_WEIGHTS)
    rng = np.random.default_rng(derive_seed("plan", GENERATOR_VERSION, size, seed))
    cells: list[tuple[str, str, str]] = []
    for d in DIFFICULTIES:
        scenes = scenes_for(d)
        items = [(d, c) for c in CATEGORIES for _ in range(table[d, c])]
        # Every scene gets the same share of each category: deal the sorted list round-robin
        # from a random scene offset, then shuffle the order.
        offset = int(rng.integers(len(scenes)))
        cells += [(d, c, scenes[(i + offset) % len(scenes)]) for i, (d, c) in enumerate(items)]
    order = rng.permutation(len(cells))
    cells = [cells[i] for i in order]
    per_scene = Counter(s for _, _, s in cells)
    n_cities = {s: max(1, round(n / TASKS_PER_CITY)) for s, n in per_scene.items()}
    scene_rank: Counter = Counter()
    placed = []
    for d, c, s in cells:
        placed.append((s, scene_rank[s] % n_cities[s], d, c))
        scene_rank[s] += 1
    # Task ids run city by city (shuffled inside a city): a simulator that caches a few cities
    # then builds each city once when it runs the tasks in file order.
    placed.sort(key=lambda t: (int(t[0]), t[1]))
    seen: Counter = Counter()
    specs = []
    for i, (s, city, d, c) in enumerate(placed):
        specs.append(TaskSpec(i, d, c, s, city, derive_seed("city", seed, s, city), seen[s, city, d, c]))
        seen[s, city, d, c] += 1
    return specs


def city_counts(size: int, seed: int = 0) -> dict[str, int]:
    """Cities per scene in the plan of this size."""
    out: Counter = Counter()
    for s in plan(size, seed):
        out[s.scene_id] = max(out[s.scene_id], s.city + 1)
    return dict(out)


def fallbacks(spec: TaskSpec, n_cities: dict[str, int], extra: int = 2) -> list[tuple[str, int]]:
    """Where a task goes when its city has no target that fits: the scene's other cities, then
    the cities of the other scenes of its size class, then `extra` new cities of its own scene."""
    own = [(spec.scene_id, (spec.city + j) % n_cities[spec.scene_id]) for j in range(1, n_cities[spec.scene_id])]
    others = [(s, c) for s in scenes_for(spec.difficulty) if s != spec.scene_id for c in range(n_cities.get(s, 1))]
    new = [(spec.scene_id, n_cities[spec.scene_id] + j) for j in range(extra)]
    return own + others + new


def stratified_subset(specs: list[TaskSpec], fraction: float = SUBSET_FRACTION, seed: int = 0) -> list[TaskSpec]:
    """A share of every (difficulty, category) cell, chosen at random inside the cell.

    The cell sizes form the `joint_counts` table of the scaled difficulty and category counts,
    fitted to the full plan's table: both distributions of the subset are exactly the full
    plan's, scaled, and every cell is within a task or two of a quarter of its full size.
    """
    n = round(len(specs) * fraction)
    cells: dict[tuple[str, str], list[TaskSpec]] = {}
    for s in specs:
        cells.setdefault((s.difficulty, s.category), []).append(s)
    drow, dcol = Counter(s.difficulty for s in specs), Counter(s.category for s in specs)
    # weights that make the fitted table the full plan's table, scaled
    weights = {(d, c): len(v) * len(specs) / (drow[d] * dcol[c]) for (d, c), v in cells.items()}
    want = joint_counts(scaled_counts(dict(drow), n), scaled_counts(dict(dcol), n), weights)
    rng = np.random.default_rng(derive_seed("subset", GENERATOR_VERSION, len(specs), seed, fraction))
    chosen: list[TaskSpec] = []
    for (d, c), members in cells.items():
        k = min(want.get((d, c), 0), len(members))
        pick = rng.choice(len(members), size=k, replace=False)
        chosen += [members[i] for i in sorted(pick)]
    return sorted(chosen, key=lambda s: s.index)
