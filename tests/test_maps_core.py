"""The shared maps: grid indexing, semantic majority, occupancy / frontiers, visibility, uncertainty."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "support"))

from avos_testkit import BoxesConfig, BoxesSim  # noqa: E402

from avos_core.errors import AvosError  # noqa: E402
from avos_nav.maps import (FREE, OCCUPIED, UNKNOWN, OccupancyMap, SemanticMap, VoxelGrid, render_depth,  # noqa: E402
                           visible_in_depth, visible_in_observation)
from avos_plugins.prpsearcher.cognitive import CognitiveMap  # noqa: E402
from avos_plugins.prpsearcher.uncertainty import UncertaintyMap  # noqa: E402
from avos_core.types import Pose, SceneInfo, Task  # noqa: E402

SCENE = SceneInfo("b1", -50, 50, -50, 50, 1, 30, step_x=10, step_z=5)


def boxes_obs(pose: Pose, w: int = 64, h: int = 48):
    sim = BoxesSim(BoxesConfig(width=w, height=h))
    task = Task("t", SCENE, "easy", "", "x", (12, 31, 1), pose)
    return sim.reset(task)


def test_grid_roundtrip_and_bounds():
    g = VoxelGrid.from_scene(SCENE, 1.0, 1.0)
    assert g.shape == (100, 100, 30) and g.origin[2] == 0.0
    pts = np.array([[-49.5, -49.5, 0.5], [49.9, 49.9, 29.9], [0.2, -0.2, 3.7]])
    idx = g.index(pts)
    assert g.inside(idx).all()
    flat = g.flat(idx)
    assert np.array_equal(g.unflat(flat), idx)
    assert np.allclose(g.center(flat), np.floor(pts) + 0.5)
    assert not g.inside(g.index(np.array([[60.0, 0, 1], [0, 0, -1]]))).any()
    near = g.cells_within(np.array([0.0, 0.0, 5.0]), 1.0)
    assert 0 < len(near) <= 8
    with pytest.raises(AvosError):
        VoxelGrid.from_bounds([0, 0, 0], [1, 1, 1], 0.0)


def test_semantic_majority_is_dynamic():
    g = VoxelGrid.from_bounds([0, 0, 0], [10, 10, 10], 1.0)
    m = SemanticMap(g, ["car", "tree"])
    p = np.array([[1.5, 1.5, 1.5]])
    m.update(np.repeat(p, 3, 0), np.array([0, 0, 0]))
    assert m.label_names(m.label_of(g.flat_of_points(p))) == ["car"]
    m.update(np.repeat(p, 5, 0), np.array([1, 1, 1, 1, 1]))  # later views outvote
    assert m.label_names(m.label_of(g.flat_of_points(p))) == ["tree"]
    m.update(np.repeat(p, 9, 0), np.full(9, -1))  # background wins once it is the majority
    assert m.label_of(g.flat_of_points(p))[0] == -1
    flat, lab = m.labelled()
    assert len(flat) == 0
    # class list may grow, counts are kept
    k = m.add_class("bench")
    m.update(np.repeat(np.array([[5.5, 5.5, 5.5]]), 2, 0), np.array([k, k]))
    flat, lab = m.labelled()
    assert m.label_names(lab) == ["bench"] and m.counts_of(g.flat_of_points(p))[0].tolist() == [9, 3, 5, 0]


def test_semantic_without_background_ignores_unlabelled():
    g = VoxelGrid.from_bounds([0, 0, 0], [4, 4, 4], 1.0)
    m = SemanticMap(g, ["car"], count_background=False)
    p = np.array([[1.5, 1.5, 1.5]] * 5)
    m.update(p, np.array([0, -1, -1, -1, -1]))
    assert m.label_names(m.labelled()[1]) == ["car"]


def test_occupancy_free_occupied_unknown_and_frontier():
    obs = boxes_obs(Pose(0, 0, 10, 0, 0))  # looking east at the 30..40 building
    g = VoxelGrid.from_scene(SCENE, 2.0, 2.0)
    occ = OccupancyMap(g, stride=2, free_stride=2)
    occ.update(obs)
    wall = g.flat_of_points(np.array([[30.5, 0.0, 10.0]]))
    front = g.flat_of_points(np.array([[15.0, 0.0, 10.0]]))
    behind = g.flat_of_points(np.array([[45.0, 0.0, 10.0]]))
    assert occ.state[wall][0] == OCCUPIED
    assert occ.state[front][0] == FREE
    assert occ.state[behind][0] == UNKNOWN
    fr = occ.frontier_mask()
    assert fr.any() and np.all(occ.state[fr] == FREE)
    assert occ.segment_blocked(np.array([20.0, 0, 10]), np.array([36.0, 0, 10]), 1.0)
    assert not occ.segment_blocked(np.array([0.0, 0, 10]), np.array([10.0, 0, 10]), 1.0)


def test_visibility_uses_depth_for_occlusion():
    obs = boxes_obs(Pose(0, 0, 10, 0, 0))
    pts = np.array([[20.0, 0, 10], [45.0, 0, 10], [-20.0, 0, 10], [20.0, 0, 20]])
    vis = visible_in_observation(pts, obs, margin=0.5)
    assert vis.tolist() == [True, False, False, True]  # in front / behind the wall / behind us / sky


def test_render_depth_occludes_like_the_real_view():
    obs = boxes_obs(Pose(0, 0, 10, 0, 0))
    g = VoxelGrid.from_scene(SCENE, 2.0, 2.0)
    occ = OccupancyMap(g, stride=1, free_stride=4)
    occ.update(obs)
    pred = render_depth(occ.occupied_centers(), 2.0, obs.pose, obs.intrinsics, obs.max_depth)
    pts = np.array([[20.0, 0, 10], [45.0, 0, 10]])
    assert visible_in_depth(pts, pred, obs.intrinsics, obs.pose, obs.max_depth, 1.0).tolist() == [True, False]
    centre = obs.depth[24, 32]
    assert abs(pred[24, 32] - centre) < 2.5


def test_uncertainty_code_clears_near_more_than_far_and_paper_the_opposite():
    g = VoxelGrid.from_bounds([0, 0, 0], [100, 10, 10], 10.0)
    near, far = g.flat_of_points(np.array([[15.0, 5, 5]])), g.flat_of_points(np.array([[85.0, 5, 5]]))
    cam = np.array([0.0, 5, 5])
    code = UncertaintyMap(g, "code", 0.15, 10.0)
    code.observe(np.concatenate([near, far]), cam)
    assert code.values[near, 1] < code.values[far, 1] < 1.0
    assert code.values[near, 0] == 1.0  # the face pointing away is not seen
    paper = UncertaintyMap(g, "paper", 0.015)
    paper.observe(np.concatenate([near, far]), cam)
    assert paper.values[near, 1] > paper.values[far, 1]
    before = code.total()
    r = code.reduction(near, cam)
    assert r > 0 and code.total() == before
    assert abs(code.observe(near, cam) - r) < 1e-4
    with pytest.raises(AvosError):
        UncertaintyMap(g, "bogus")


def test_cognitive_map_and_denoising():
    g = VoxelGrid.from_bounds([0, 0, 0], [10, 10, 10], 1.0)
    s = SemanticMap(g, ["car", "tree"])
    pts = np.array([[1.5, 1.5, 1.5], [2.5, 1.5, 1.5], [7.5, 7.5, 1.5]])
    s.update(pts, np.array([0, 0, 1]))
    c = CognitiveMap(s)
    c.set_attraction({"car": 0.9, "tree": 0.3})
    flat, top = c.max_cells()
    assert top == pytest.approx(0.9) and sorted(flat.tolist()) == sorted(g.flat_of_points(pts[:2]).tolist())
    c.recognise(flat)
    flat2, top2 = c.max_cells()
    assert top2 == pytest.approx(0.3) and flat2.tolist() == g.flat_of_points(pts[2:]).tolist()
    assert c.topdown().max() == pytest.approx(0.3)


def test_semantic_map_ply_export(tmp_path):
    g = VoxelGrid.from_bounds([0, 0, 0], [10, 10, 10], 1.0)
    s = SemanticMap(g, ["car"])
    s.update(np.array([[1.5, 1.5, 1.5], [3.5, 1.5, 1.5]]), np.array([0, 0]))
    s.write_ply(tmp_path / "sem.ply")
    import open3d as o3d

    vg = o3d.io.read_voxel_grid(str(tmp_path / "sem.ply"))
    assert len(vg.get_voxels()) == 2
