"""The lattice DBSCAN of the exploitation advice gives sklearn's labels, numbered the same way."""
import numpy as np
import pytest
from sklearn.cluster import DBSCAN

from avos_plugins.prpsearcher.planner import dbscan_lattice


@pytest.mark.parametrize("seed", range(40))
def test_lattice_dbscan_equals_sklearn(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 120))
    cells = np.unique(rng.integers(0, int(rng.integers(3, 12)), size=(n, 3)), axis=0)
    cells = cells[rng.permutation(len(cells))]
    weight = rng.integers(1, 4, size=len(cells)).astype(float) if seed % 2 else np.ones(len(cells))
    eps = float(rng.choice([1.0, 1.5, 2.0]))
    want = DBSCAN(eps=eps, min_samples=3).fit(cells, sample_weight=weight).labels_
    got = dbscan_lattice(cells, weight, eps, 3)
    assert got is not None and np.array_equal(got, want)


def test_lattice_dbscan_declines_what_it_cannot_do_exactly():
    assert dbscan_lattice(np.array([[0.5, 0.0, 0.0]]), np.ones(1), 1.0, 3) is None  # not on the lattice
    assert dbscan_lattice(np.zeros((2, 3)), np.ones(2), 10.0, 3) is None  # eps too large: sklearn does it


def test_exploitation_keeps_its_goal_cluster_with_goal_keep_share():
    from collections import Counter
    from types import SimpleNamespace

    from avos_core.types import Action, Pose, SceneInfo
    from avos_nav.maps import VoxelGrid
    from avos_plugins.prpsearcher.planner import PlannerConfig, PRPPlanner

    scene = SceneInfo("t", -60.0, 60.0, -60.0, 60.0, 0.0, 20.0, step_x=10.0, step_z=5.0)
    grid = VoxelGrid.from_scene(scene, 1.0, 1.0)

    def block(x, n):  # n cells in a row at x, y = 0, z = 5
        return grid.flat(np.stack([np.full(n, x), np.arange(n), np.full(n, 5)], axis=1))

    o = grid.index(np.array([[0.0, 0.0, 5.0]]))[0]
    cells = np.concatenate([block(o[0] + 15, 30), block(o[0] - 30, 40)])  # near: 30 cells, far: 40
    cog = SimpleNamespace(grid=grid, max_cells=lambda: (cells, 1.0), recognise=lambda c: None)

    def goal(share, last):
        p = PRPPlanner(PlannerConfig(goal_keep_share=share), llm=object())
        p.task = SimpleNamespace(scene=scene)
        mem = SimpleNamespace(cognitive=cog, goal=last, goal_steps=0, goal_flips=0, last=None, trajectory=[],
                              counters=Counter())
        obs = SimpleNamespace(pose=Pose(0.0, 0.0, 5.0, 0.0))
        p._exploitation(obs, mem, [Action.GO_FORWARD, Action.TURN_LEFT])
        return mem.goal

    near = grid.center(block(o[0] + 15, 30)).mean(axis=0)
    assert goal(0.0, near)[0] < 0  # the paper's rule: the largest cluster, wherever the last goal was
    assert np.allclose(goal(0.5, near), near)  # kept: 30 cells are at least half of 40
    assert goal(0.8, near)[0] < 0  # not kept: 30 < 0.8 x 40
    assert goal(0.5, None)[0] < 0  # no last goal: the largest
