"""The task-mix plan: the paper's distributions exactly, the difficulty/scene rule, the subset."""
from collections import Counter

import pytest

from avos_core.errors import AvosError
from avos_core.tasks import PAPER_CATEGORY_COUNTS
from avos_plugins.citysim.benchmark.plan import (PAPER_DIFFICULTY_COUNTS, SMALL_SCENE_M2, city_counts, fallbacks,
                                            joint_counts, plan, scaled_counts, stratified_subset)
from avos_plugins.citysim.scenes import SCENES


@pytest.fixture(scope="module")
def full():
    return plan(2420, 0)


def test_full_plan_has_the_papers_distributions(full):
    assert len(full) == 2420
    assert Counter(s.difficulty for s in full) == {"easy": 1320, "medium": 720, "hard": 380}
    assert Counter(s.category for s in full) == {"building": 620, "vehicle": 280, "shop": 300, "billboard": 340,
                                                "sign": 320, "facility": 560}
    assert [s.index for s in full] == list(range(2420))


def test_difficulty_follows_scene_size(full):
    for s in full:
        small = SCENES[s.scene_id].area_m2 < SMALL_SCENE_M2
        assert small == (s.difficulty == "easy"), s
    assert {s.scene_id for s in full} == set(SCENES)


def test_subset_is_a_stratified_quarter(full):
    sub = stratified_subset(full)
    assert len(sub) == 605
    assert {s.index for s in sub} <= {s.index for s in full}
    assert Counter(s.difficulty for s in sub) == {"easy": 330, "medium": 180, "hard": 95}
    assert Counter(s.category for s in sub) == {"building": 155, "vehicle": 70, "shop": 75, "billboard": 85,
                                               "sign": 80, "facility": 140}
    cells_full = Counter((s.difficulty, s.category) for s in full)
    cells_sub = Counter((s.difficulty, s.category) for s in sub)
    assert all(abs(cells_sub[k] - cells_full[k] / 4) <= 1 for k in cells_full)


def test_plan_is_deterministic_and_seeded(full):
    assert plan(2420, 0) == full
    other = plan(2420, 1)
    assert [(s.difficulty, s.category) for s in other] != [(s.difficulty, s.category) for s in full]
    assert Counter(s.difficulty for s in other) == Counter(s.difficulty for s in full)


@pytest.mark.parametrize("size", [18, 48, 605, 1000])
def test_other_sizes_scale_the_papers_counts(size):
    p = plan(size, 3)
    assert len(p) == size
    assert Counter(s.difficulty for s in p) == scaled_counts(PAPER_DIFFICULTY_COUNTS, size)
    assert Counter(s.category for s in p) == scaled_counts(PAPER_CATEGORY_COUNTS, size)
    if size >= 48:  # from 48 tasks on, every difficulty has at least one task of each category
        assert set(Counter((s.difficulty, s.category) for s in p)) == {(d, c) for d in PAPER_DIFFICULTY_COUNTS
                                                                      for c in PAPER_CATEGORY_COUNTS}


def test_joint_counts_keep_both_margins():
    rows, cols = {"a": 7, "b": 3}, {"x": 5, "y": 4, "z": 1}
    t = joint_counts(rows, cols)
    assert {r: sum(t[r, c] for c in cols) for r in rows} == rows
    assert {c: sum(t[r, c] for r in rows) for c in cols} == cols
    with pytest.raises(AvosError):
        joint_counts({"a": 1}, {"x": 2})


def test_tasks_come_city_by_city(full):
    keys = [(s.scene_id, s.city) for s in full]
    assert keys == sorted(keys, key=lambda k: (int(k[0]), k[1]))
    assert sum(city_counts(2420).values()) == len(set(keys))


def test_fallbacks_stay_in_the_size_class(full):
    n = city_counts(2420)
    for s in full[:: 97]:
        chain = fallbacks(s, n)
        assert (s.scene_id, s.city) not in chain
        assert all((SCENES[sc].area_m2 < SMALL_SCENE_M2) == (s.difficulty == "easy") for sc, _ in chain)


def test_too_small_a_benchmark_is_refused():
    with pytest.raises(AvosError, match="at least 18"):
        plan(10, 0)


def test_low_variety_medium_cells_are_weighted_down(full):
    cells = Counter((s.difficulty, s.category) for s in full)
    for cat in ("vehicle", "billboard", "facility"):
        independent = 720 * PAPER_CATEGORY_COUNTS[cat] / 2420
        assert cells["medium", cat] < 0.6 * independent
    for cat in ("building", "shop", "sign"):
        assert cells["medium", cat] > 720 * PAPER_CATEGORY_COUNTS[cat] / 2420
