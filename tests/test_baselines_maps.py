"""Frontiers, the action lattice and value maps (avos_plugins.baselines.frontiers / value)."""
import numpy as np
import pytest

from avos_plugins.baselines.frontiers import ActionLattice, cluster_frontiers, frontier_mask
from avos_plugins.baselines.value import ValueMap, reduce_per_cell, view_confidence
from avos_core.types import Action, Intrinsics, Pose, SceneInfo


def test_frontier_is_free_next_to_unknown_and_grid_edge_is_not_unknown():
    free = np.zeros((5, 5, 3), bool)
    unknown = np.zeros_like(free)
    free[:, :, :] = True
    free[4, :, :] = False
    unknown[4, :, :] = True
    m = frontier_mask(free, unknown)
    assert m[3].all() and not m[:3].any() and not m[4].any()
    # an all-free grid has no frontier even at its border
    assert not frontier_mask(np.ones((3, 3, 3), bool), np.zeros((3, 3, 3), bool)).any()


def test_clusters_keep_the_largest_and_drop_small_ones():
    mask = np.zeros((20, 20, 2), bool)
    mask[0:10, 0, 0] = True  # 10 voxels
    mask[15, 10:14, 1] = True  # 4 voxels
    mask[19, 19, 0] = True  # 1 voxel
    fr = cluster_frontiers(mask, origin=np.zeros(3), cell=np.array([2.0, 2.0, 5.0]), min_size=2, keep=5)
    assert [f.size for f in fr] == [10, 4]
    assert np.allclose(fr[0].waypoint[1:], [1.0, 2.5]) and 1.0 <= fr[0].waypoint[0] <= 19.0
    assert mask[tuple(fr[1].voxels.T)].all()
    assert len(cluster_frontiers(mask, np.zeros(3), np.ones(3), min_size=1, keep=1)) == 1


def scene():
    return SceneInfo("s", -50, 50, -50, 50, 0, 20, step_x=10, step_z=5)


def test_lattice_paths_are_metres_flown_and_avoid_obstacles():
    lat = ActionLattice(scene(), Pose(0, 0, 10, yaw=0))
    src = lat.node_of([0, 0, 10])
    dist, pred = lat.shortest_paths(src)
    goal = lat.node_of([30, 20, 15])
    assert dist[goal] == pytest.approx(30 + 20 + 5)
    # a wall at x = 10..12 across y in [-50, 50] and all heights: the only way is around... none, so unreachable
    wall = lambda p: (p[:, 0] > 8) & (p[:, 0] < 12)  # noqa: E731
    dist2, _ = lat.shortest_paths(src, wall)
    assert not np.isfinite(dist2[goal])
    # a pillar at (10, 0) of every height: going to (20, 0) takes a 20 m detour sideways
    pillar = lambda p: (np.abs(p[:, 0] - 10) < 3) & (np.abs(p[:, 1]) < 3)  # noqa: E731
    dist3, pred3 = lat.shortest_paths(src, pillar)
    g = lat.node_of([20, 0, 10])
    assert dist3[g] == pytest.approx(40.0)
    hop = lat.first_hop(pred3, src, g)
    assert hop is not None and not pillar(lat.positions[[hop]])[0]


def test_refused_moves_are_never_planned_again():
    lat = ActionLattice(scene(), Pose(0, 0, 10, yaw=0))
    a, b = lat.node_of([0, 0, 10]), lat.node_of([10, 0, 10])
    dist, _ = lat.shortest_paths(a)
    assert dist[b] == pytest.approx(10)
    lat.mark_refused(a, b)
    dist, _ = lat.shortest_paths(a)
    assert dist[b] == pytest.approx(20)  # up 5, forward 10, down 5


def test_lattice_follows_a_non_axis_start_yaw_and_actions_face_travel():
    lat = ActionLattice(scene(), Pose(0, 0, 10, yaw=45))
    pose = Pose(0, 0, 10, yaw=45)
    src = lat.node_of(pose.position)
    ahead = lat.node_of(pose.position + 10 * pose.heading())
    assert np.allclose(lat.positions[ahead], pose.position + 10 * pose.heading())
    assert lat.move_action(pose, src, ahead) is Action.GO_FORWARD
    left = lat.node_of(pose.position + 10 * np.array([-np.sin(np.pi / 4), np.cos(np.pi / 4), 0]))
    assert lat.move_action(pose, src, left, face_travel=True) is Action.TURN_LEFT
    assert lat.move_action(pose, src, left, face_travel=False) is Action.GO_LEFT
    up = lat.node_of(pose.position + [0, 0, 5])
    assert lat.move_action(pose, src, up) is Action.GO_UP


def test_value_fusion_is_confidence_weighted():
    vm = ValueMap((4,))
    vm.fuse(np.array([0, 1]), np.array([1.0, 1.0]), np.array([1.0, 0.5]))
    vm.fuse(np.array([0]), 0.0, 1.0)
    assert vm.value[0] == pytest.approx(0.5) and vm.confidence[0] == pytest.approx(1.0)
    vm.fuse(np.array([1]), 0.0, 0.5)
    assert vm.value[1] == pytest.approx(0.5)
    # a low-confidence observation barely moves a confident cell
    vm2 = ValueMap((1,))
    vm2.fuse([0], 1.0, 1.0)
    vm2.fuse([0], 0.0, 0.01)
    assert vm2.value[0] > 0.98
    assert vm.value[3] == 0 and vm.confidence[3] == 0


def test_minimum_update_keeps_the_lowest_score():
    vm = ValueMap((3,), init_value=10.0)
    vm.minimum(np.array([0, 0, 1]), np.array([7.0, 3.0, 8.0]))
    vm.minimum(np.array([1]), 9.0)
    assert vm.value.tolist() == [3.0, 8.0, 10.0]


def test_repeated_cells_are_reduced_once():
    cells, v, w = reduce_per_cell(np.array([2, 2, 5]), np.array([1.0, 0.0, 0.4]), np.array([3.0, 1.0, 1.0]))
    assert cells.tolist() == [2, 5] and v[0] == pytest.approx(0.75) and w[0] == pytest.approx(2.0)


def test_view_confidence_is_one_on_axis_and_zero_at_the_border():
    intr = Intrinsics()
    c = view_confidence(np.array([319.5, 0 - 0.5, 639.5 + 0.5, 480]), intr)
    assert c[0] == pytest.approx(1.0) and c[1] == pytest.approx(0.0, abs=1e-9) and c[2] == pytest.approx(0.0, abs=1e-9)
    theta = np.degrees(np.arctan((480.5 - 320) / 320))
    assert c[3] == pytest.approx(np.cos(np.radians(theta / 45.0 * 90.0)) ** 2)
