"""citysim as a simulator: swept moves (collision, out of bounds), the oracle with occlusion, task checks."""
from __future__ import annotations

import numpy as np
import pytest

import avos_plugins.citysim.sim as sim_mod
from avos_core.config import build
from avos_core.errors import AvosError
from avos_core.types import Action, Pose, Task
from avos_plugins.citysim import city as C
from avos_plugins.citysim.builder import CityBuilder, build_city
from avos_plugins.citysim.city import VOCABULARY
from avos_plugins.citysim.scenes import scene_info, scene_spec


def make_sim(**cfg):
    return build("simulator", {"name": "citysim", "width": 160, "height": 120, **cfg}, "simulator")


def task(start: Pose, scene: str = "1", target=(0.0, 0.0, 0.0), **extras) -> Task:
    ex = {"scene_seed": 0, **extras}
    return Task("t1", scene_info(scene), "easy", "", "a thing", tuple(target), start, extras=ex)


def facade_pose(city, dist: float):
    """A pose `dist` metres in front of an in-bounds building's facade, facing it, at 6 m."""
    s = city.scene
    for b in city.objects_of("building"):
        yaw = b.attrs["facing"]
        f = np.array([np.cos(np.radians(yaw)), np.sin(np.radians(yaw))])
        half = (b.aabb_max[:2] - b.aabb_min[:2]) / 2
        front = b.center[:2] + f * (abs(f[0]) * half[0] + abs(f[1]) * half[1])
        p = front + f * dist
        back = p + f * 10.5  # where backing away leads
        inside = all(s.x_min + 1 < q[0] < s.x_max - 1 and s.y_min + 1 < q[1] < s.y_max - 1 for q in (p, back))
        if inside and b.attrs["height"] > 8 and not city.move_blocked([*p, 6.0], [*back, 6.0], 0.5):
            pose = Pose(float(p[0]), float(p[1]), 6.0, float(yaw + 180.0), 0.0)
            if city.point_clear(pose.position[None], 1.0)[0]:
                return b, pose
    raise AssertionError("no suitable building")


def test_move_into_a_wall_is_refused_and_counts():
    city = build_city("1", 0)
    b, pose = facade_pose(city, 4.0)
    sim = make_sim()
    obs = sim.reset(task(pose))
    assert not hasattr(obs, "segmentation")  # ground truth is privileged: privileged_frame(), for the gt segmenter
    assert sim.privileged_frame().classes == VOCABULARY and sim.privileged_frame().pose == obs.pose
    out = sim.step(Action.GO_FORWARD)  # 10 m forward through the facade 4 m ahead
    assert (out.moved, out.refused) == (False, "collision")
    assert out.observation.pose == pose
    # turning on the spot is always allowed; backing away (after two turns) is free
    assert sim.step(Action.TURN_LEFT).moved and sim.step(Action.TURN_LEFT).moved
    out = sim.step(Action.GO_FORWARD)
    assert out.refused is None and out.moved
    assert np.linalg.norm(out.observation.pose.position - pose.position) == pytest.approx(10.0)


def test_move_out_of_bounds_is_refused():
    s = scene_info("1")
    sim = make_sim()
    start = Pose(s.x_max - 5.0, 0.0, s.z_max, 0.0, -30.0)
    sim.reset(task(start))
    out = sim.step(Action.GO_FORWARD)
    assert (out.moved, out.refused) == (False, "out_of_bounds") and sim.pose == start
    out = sim.step(Action.GO_UP)
    assert (out.moved, out.refused) == (False, "out_of_bounds")


def test_swept_test_catches_thin_obstacles_and_is_vectorised():
    g = CityBuilder(scene_spec("1"), 0)
    wid = g.new("railing", color="white")
    g.mb.quad([5.0, -3.0, 9.0], [0, 6.0, 0], [0, 0, -6.0], g.atlas.solid((255, 255, 255)), wid, C.CLS["railing"])
    city = g.finish()
    P0 = np.array([[0, 0, 6.0], [0, 0, 6.0], [0, 0, 6.0], [0, 4.0, 6.0], [4.0, 0, 6.0]])
    P1 = np.array([[10, 0, 6.0], [0, 10, 6.0], [4.7, 0, 6.0], [10, 4.0, 6.0], [4.0, 0, 6.0]])
    got = city.moves_blocked(P0, P1, 0.5)
    # through the plane; parallel to it; stopping 0.3 m short (inside the clearance); passing
    # 1 m beside its edge; standing still 1 m from it
    assert got.tolist() == [True, False, True, False, False]
    assert [city.move_blocked(a, b, 0.5) for a, b in zip(P0, P1)] == got.tolist()
    assert city.move_blocked([0, 4.0, 6.0], [10, 4.0, 6.0], 1.5)  # the edge is 1 m away: inside 1.5 m


def test_oracle_needs_unoccluded_target_pixels(monkeypatch):
    g = CityBuilder(scene_spec("1"), 0)
    target = g.new("vending machine", color="red")
    g.mb.box(20.0, 0.0, 0.0, 180.0, 2.0, 2.0, 3.0, g.atlas.solid((220, 20, 20)), target, C.CLS["vending machine"])
    wall = g.new("building", color="grey")
    g.mb.box(10.0, 0.0, 0.0, 180.0, 12.0, 1.0, 8.0, g.atlas.solid((120, 120, 120)), wall, C.CLS["building"])
    city = g.finish()
    monkeypatch.setattr(sim_mod, "build_city", lambda scene_id, seed: city)
    sim = make_sim(min_target_pixels=20)
    sim.reset(task(Pose(0.0, 0.0, 2.0, 0.0, 0.0), target=(20.0, 0.0, 1.5), target_id=target))
    assert sim.target_id == target
    assert sim.target_pixels() == 0 and not sim.target_visible()  # behind the wall
    out = sim.step(Action.GO_UP)  # 5 m up: still below the 8 m wall top, the box's top hidden
    assert out.moved and not sim.target_visible()
    sim.step(Action.GO_UP)  # 12 m up: the line of sight to the box's top still grazes the wall
    assert sim.pose.z == 12.0 and not sim.target_visible()
    sim.pose = Pose(0.0, 0.0, 16.0, 0.0, -35.0)  # 16 m, looking down: over the wall
    assert sim.target_pixels() >= 20 and sim.target_visible()
    # without target_id the target is the object nearest the target position
    sim.reset(task(Pose(0.0, 0.0, 2.0, 0.0, 0.0), target=(20.5, 0.3, 1.0)))
    assert sim.target_id == target
    # the threshold is configurable
    big = make_sim(min_target_pixels=10**6)
    big.reset(task(Pose(0.0, 0.0, 16.0, 0.0, -35.0), target_id=target))
    assert not big.target_visible()


def test_check_task_refuses_published_tasks():
    sim = make_sim()
    published = Task("7", scene_info("2"), "easy", "x.png", "A red car", (1.0, 2.0, 0.0), Pose(0, 0, 5),
                     extras={"mission_grade": "1", "frame": "airsim_ned"})
    why = sim.check_task(published)
    assert why and "simulator=airsim" in why and "scene_seed" in why
    with pytest.raises(AvosError, match="simulator=airsim"):
        sim.reset(published)
    assert sim.check_task(task(Pose(0, 0, 5))) is None
    unknown = Task("8", scene_info("1").__class__("9", -1, 1, -1, 1, 0, 1), "easy", "", "", (0, 0, 0), Pose(0, 0, 1),
                   extras={"scene_seed": 1})
    assert "valid: 1, 2, 3, 4, 5, 6" in sim.check_task(unknown)


def test_bad_config_is_a_one_line_error():
    with pytest.raises(AvosError, match="simulator.clearance"):
        make_sim(clearance=-1.0)
    with pytest.raises(AvosError, match="valid keys"):
        make_sim(colour=1)


def test_open_air_early_out_agrees_with_the_full_sweep():
    city = build_city("1", 0)
    s = city.scene
    rng = np.random.default_rng(0)
    n = 3000
    P0 = np.stack([rng.uniform(s.x_min, s.x_max, n), rng.uniform(s.y_min, s.y_max, n), rng.uniform(1, s.z_max, n)], 1)
    ang = rng.integers(0, 4, n) * np.pi / 2
    P1 = P0 + np.stack([10 * np.cos(ang), 10 * np.sin(ang), rng.choice([-5.0, 0.0, 5.0], n)], 1)
    fast = city.moves_blocked(P0, P1, 0.5)
    assert 0.05 < fast.mean() < 0.95
    assert np.array_equal(fast, city._swept(P0, P1, 0.5))


def test_frame_cache_serves_a_pose_flown_again_with_the_same_read_only_bits():
    city = build_city("1", 0)
    _, pose = facade_pose(city, 4.0)
    cached, fresh = make_sim(), make_sim(frame_cache=0)
    a = [cached.reset(task(pose))]
    b = [fresh.reset(task(pose))]
    ia, ib = [cached.privileged_frame()], [fresh.privileged_frame()]
    # a refused move, two turns away and two back: the poses repeat, the frames must too
    for act in (Action.GO_FORWARD, Action.TURN_LEFT, Action.TURN_LEFT, Action.TURN_RIGHT, Action.TURN_RIGHT):
        a.append(cached.step(act).observation)
        b.append(fresh.step(act).observation)
        ia.append(cached.privileged_frame())
        ib.append(fresh.privileged_frame())
    assert a[1].rgb is a[0].rgb and a[4].depth is a[2].depth  # served from the cache
    assert a[2].rgb is not a[0].rgb  # another yaw is another frame
    for x, y, sx, sy in zip(a, b, ia, ib):
        assert x.pose == y.pose == sx.pose
        for f in ("rgb", "depth"):
            assert np.array_equal(getattr(x, f), getattr(y, f))
        assert np.array_equal(sx.instance, sy.instance)  # one task, one permutation of the ids
    with pytest.raises(ValueError):
        a[0].rgb[0, 0] = 0  # an agent cannot change what the next visit sees
    with pytest.raises(AvosError, match="simulator.frame_cache"):
        make_sim(frame_cache=-1)
