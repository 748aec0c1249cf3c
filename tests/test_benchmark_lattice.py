"""Optimal path length on the action lattice, checked by hand."""
import numpy as np
import pytest

from avos_nav.motion import apply_action
from avos_core.types import Action, Pose, SceneInfo
from avos_plugins.citysim.benchmark.lattice import Lattice, count_actions, path_actions, shortest_path

SCENE = SceneInfo("t", -20, 20, -20, 20, 0, 10, step_x=10, step_z=5)


def wall(lat, y_gap=15.0, top=7.5):
    """A wall in the plane x = 5 for y < y_gap and z < top."""
    def blocked(S, T, K):
        P0, P1 = lat.positions[S], lat.positions[T]
        crosses = (np.minimum(P0[:, 0], P1[:, 0]) < 5) & (np.maximum(P0[:, 0], P1[:, 0]) > 5)
        return crosses & (P0[:, 1] < y_gap) & (P0[:, 2] < top)
    return blocked


def at(lat, *p):
    return lat.index(np.array(p, float))


def goal_node(node, yaw=0.0):
    return lambda nodes: (node, yaw) if node in nodes else None


def test_lattice_covers_the_scene():
    lat = Lattice(SCENE)
    assert lat.shape == (5, 5, 3)
    assert list(lat.zs) == [0, 5, 10]
    assert lat.unit == 5 and list(lat.cost) == [2, 2, 2, 2, 1, 1]


def test_over_the_wall_beats_around_it():
    # straight: 40 m but blocked; over: up 10 + 40 + down 10 = 60 m; around (y = 20): 20 + 40 + 20 = 80 m
    lat = Lattice(SCENE)
    r = shortest_path(lat, at(lat, -20, 0, 0), wall(lat), goal_node(at(lat, 20, 0, 0)), 400)
    assert r.length == 60.0
    assert max(lat.positions[n][2] for n in r.nodes) == 10.0


def test_around_when_the_wall_is_too_high():
    lat = Lattice(SCENE)
    r = shortest_path(lat, at(lat, -20, 0, 0), wall(lat, top=99), goal_node(at(lat, 20, 0, 0)), 400)
    assert r.length == 80.0


def test_free_straight_line_and_unreachable_goal():
    lat = Lattice(SCENE)
    free = lambda S, T, K: np.zeros(len(S), bool)  # noqa: E731
    assert shortest_path(lat, at(lat, -20, 0, 0), free, goal_node(at(lat, 20, 0, 0)), 400).length == 40.0
    sealed = wall(lat, y_gap=99, top=99)
    assert shortest_path(lat, at(lat, -20, 0, 0), sealed, goal_node(at(lat, 20, 0, 0)), 400) is None
    assert shortest_path(lat, at(lat, -20, 0, 0), free, goal_node(at(lat, 20, 0, 0)), 30) is None  # beyond max_length


def test_the_first_accepted_goal_is_a_nearest_one():
    lat = Lattice(SCENE)
    goals = {at(lat, 20, 20, 0), at(lat, 0, 0, 10)}  # 60 m and 20 m (two climbs of 5 m, then 20 m: 30 m)
    hit = lambda nodes: next(((int(n), 0.0) for n in nodes if int(n) in goals), None)  # noqa: E731
    r = shortest_path(lat, at(lat, -20, 0, 0), lambda S, T, K: np.zeros(len(S), bool), hit, 400)
    assert r.length == 30.0 and r.nodes[-1] == at(lat, 0, 0, 10)


@pytest.mark.parametrize("start_yaw", [0.0, 90.0, 180.0, -90.0])
def test_actions_fly_the_path(start_yaw):
    lat = Lattice(SCENE)
    r = shortest_path(lat, at(lat, -20, 0, 0), wall(lat), goal_node(at(lat, 20, 0, 0), 90.0), 400)
    acts = path_actions(lat, r.nodes, start_yaw, r.goal_yaw)
    pose = Pose(-20, 0, 0, yaw=start_yaw)
    flown = 0.0
    for a in acts[:-1]:
        nxt = apply_action(pose, a, SCENE.step_x, SCENE.step_z)
        flown += float(np.linalg.norm(nxt.position - pose.position))
        pose = nxt
    assert acts[-1] is Action.STOP
    assert np.allclose(pose.position, [20, 0, 0]) and pose.yaw % 360 == 90.0
    assert flown == pytest.approx(r.length)
    assert count_actions(lat, r.nodes, start_yaw, 90.0) == len(acts)
    turns = sum(a in (Action.TURN_LEFT, Action.TURN_RIGHT) for a in acts)
    assert turns <= 3
