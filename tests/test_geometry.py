"""Candidate geometry from the agent's own depth sensor: range, body-frame offset, height."""
import numpy as np
import pytest

from avos_nav.geometry import quantiles, region_geometry
from avos_nav.motion import action_toward_offset, in_view, loses_base
from avos_core.types import Action, Intrinsics, Pose


def test_region_geometry_measures_range_offset_and_height():
    intr = Intrinsics()  # 640 x 480, fx = fy = 320: 90 degrees across
    depth = np.full((480, 640), 100.0, np.float32)  # sky
    mask = np.zeros((480, 640), bool)
    mask[200:280, 480:560] = True  # right of the centre, around the horizon
    depth[mask] = 20.0
    pose = Pose(5.0, 7.0, 30.0, yaw=90.0)  # facing +y: the region is ahead and to the right
    rng, (ahead, left, up), height, width, top, low = region_geometry(depth, intr, pose, mask)
    assert width == pytest.approx(80 / 320 * 20.0, abs=0.5)
    u = (520 - 320) / 320  # the region's centre column, in focal lengths
    assert ahead == pytest.approx(20.0, abs=0.2)
    assert left == pytest.approx(-20.0 * u, abs=0.3)
    assert up == pytest.approx(0.0, abs=0.3)
    assert rng == pytest.approx(20.0 * np.sqrt(1 + u * u), abs=0.3)
    assert height == pytest.approx(80 / 320 * 20.0, abs=0.5)
    assert top == pytest.approx(30.0 + 40 / 320 * 20.0, abs=0.5)  # above the ground: the camera's 30 m and half the region
    assert low == pytest.approx((20.0, left, -40 / 320 * 20.0), abs=0.3)  # its near low corner: a face, so 20 m ahead
    cut = mask.copy()
    cut[:10] = True
    depth[cut] = 20.0
    assert region_geometry(depth, intr, pose, cut)[2] is None  # cut off by the top of the image
    assert region_geometry(depth, intr, pose, cut)[4] > top  # its top is higher, though not its whole height
    assert region_geometry(np.full((480, 640), 100.0, np.float32), intr, pose, mask) == (None,) * 6


def test_action_toward_an_offset():
    moves = [Action.GO_FORWARD, Action.GO_LEFT, Action.GO_RIGHT, Action.GO_UP, Action.GO_DOWN, Action.TURN_LEFT,
             Action.TURN_RIGHT]
    assert action_toward_offset((30.0, 0.0, 0.0), moves, 10.0, 5.0) is Action.GO_FORWARD
    assert action_toward_offset((2.0, -25.0, 0.0), moves, 10.0, 5.0) is Action.GO_RIGHT
    assert action_toward_offset((0.0, 0.0, -20.0), moves, 10.0, 5.0) is Action.GO_DOWN
    assert action_toward_offset((-30.0, 1.0, 0.0), moves, 10.0, 5.0) is Action.TURN_LEFT  # behind: turn to see it


def test_an_approach_keeps_what_it_sees_in_view():
    moves = [a for a in Action.moves() if a is not Action.STOP]
    fov = (45.0, 36.87)  # the CityAVOS camera: 90 x 73.7 degrees
    # 17 m ahead and 9 m below: Go Forward gets nearest but flies over it (out of the bottom of the view)
    assert action_toward_offset((17.0, 0.0, -9.0), moves, 10.0, 5.0) is Action.GO_FORWARD
    assert action_toward_offset((17.0, 0.0, -9.0), moves, 10.0, 5.0, fov=fov) is Action.GO_DOWN
    # 20 m ahead, 14 m to the left: Go Forward leaves it beside the UAV, Go Left keeps it ahead
    assert action_toward_offset((20.0, 14.0, 0.0), moves, 10.0, 5.0) is Action.GO_FORWARD
    assert action_toward_offset((20.0, 14.0, 0.0), moves, 10.0, 5.0, fov=fov) is Action.GO_LEFT
    # far ahead, every move that gets nearer keeps it in view: the nearest still wins
    assert action_toward_offset((60.0, 5.0, -5.0), moves, 10.0, 5.0, fov=fov) is Action.GO_FORWARD
    # out of view already (behind): nothing to keep, the plain rule
    assert action_toward_offset((-30.0, 1.0, 0.0), moves, 10.0, 5.0, fov=fov) is Action.TURN_LEFT
    assert in_view(Pose(0.0, 0.0, 0.0), np.array([20.0, 0.0, -5.0]), fov)
    assert not in_view(Pose(0.0, 0.0, 0.0), np.array([5.0, 0.0, -9.0]), fov)


def test_a_move_that_drops_an_objects_base_below_the_view_is_told_apart():
    fov = (45.0, 36.87)
    forward = [Action.GO_FORWARD, Action.GO_UP, Action.TURN_LEFT]
    # 15 m ahead and 4.4 m below, its near low corner 14.5 m ahead at the ground: Go Forward leaves 4.5 m
    assert loses_base((15.0, 0.0, -4.4), (14.5, 0.0, -5.8), forward, 10.0, 5.0, fov)
    assert not loses_base((15.0, 0.0, -4.4), (14.5, 0.0, -5.8), forward + [Action.GO_DOWN], 10.0, 5.0, fov)
    assert not loses_base((40.0, 0.0, -4.4), (39.5, 0.0, -5.8), forward, 10.0, 5.0, fov)  # far: still in view
    assert not loses_base((8.0, 0.0, -4.4), (7.5, 0.0, -7.0), forward, 10.0, 5.0, fov)  # its base is out of view now
    assert not loses_base((15.0, 0.0, -4.4), (14.5, 0.0, -5.8), [Action.GO_UP, Action.TURN_LEFT], 10.0, 5.0, fov)


def test_a_pose_keeps_one_read_only_rotation():
    pose = Pose(1.0, 2.0, 3.0, yaw=30.0, pitch=-20.0)
    R = pose.rotation()
    assert R is pose.rotation() and not R.flags.writeable  # shared by every caller: none may write to it
    assert np.allclose(R.T @ R, np.eye(3)) and np.allclose(R[:, 2], [np.cos(np.radians(-20)) * np.cos(np.radians(30)),
                                                                      np.cos(np.radians(-20)) * np.sin(np.radians(30)),
                                                                      np.sin(np.radians(-20))])
    assert pose == Pose(1.0, 2.0, 3.0, yaw=30.0, pitch=-20.0) and "_rotation" not in repr(pose)


@pytest.mark.parametrize("kind", ["spread", "ties"])
def test_quantiles_equal_numpy_bit_for_bit(kind):
    """region_geometry's one-partition quantiles are numpy's percentile and median, to the last bit
    (every length from 1, so both median formulas and the top-index case are met)."""
    rng = np.random.default_rng(3)
    for n in [*range(1, 70), 997, 2000, 5003]:
        rows = rng.normal(size=(4, n)) * 40 if kind == "spread" else rng.integers(1, 6, (4, n)).astype(float)
        for percents in ((2, 98), (0, 100), (50,), (13.7, 61.0, 99.9)):
            *got, med = quantiles(rows, percents)
            want = np.percentile(rows, percents, axis=1)
            assert all(g.tobytes() == w.tobytes() for g, w in zip(got, want)), (n, percents)
            assert med.tobytes() == np.median(rows, axis=1).tobytes(), n


def test_from_level_frame_inverts_level_frame_at_any_heading():
    """(ahead, left, up) from a pose and back: the planner's pursued place and STMR's egocentric
    grid both come from `from_level_frame`; ahead is the heading, left is 90 degrees to its left."""
    from avos_nav.geometry import from_level_frame, level_frame

    rng = np.random.default_rng(3)
    for yaw in (0.0, 90.0, -90.0, 180.0, 37.0):
        pose = Pose(3.0, -7.0, 11.0, yaw)
        off = rng.uniform(-30, 30, (5, 3))
        world = from_level_frame(off[:, 0], off[:, 1], off[:, 2], pose)
        assert world.shape == (5, 3)
        assert np.allclose(np.stack(level_frame(world - pose.position, pose), axis=-1), off)
    ahead_left = from_level_frame(10.0, 2.0, -1.0, Pose(0.0, 0.0, 5.0, 90.0))  # facing +y: left is -x
    assert np.allclose(ahead_left, [-2.0, 10.0, 4.0])
