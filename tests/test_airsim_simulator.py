"""The `airsim` simulator against the loopback AirSim double: requests, frames, oracle, faults."""
import json
import math
import socket
import time

import numpy as np
import pytest
from omegaconf import OmegaConf

from airsim_server import Box, FakeAirSim, task_world, write_palette, write_published_tasks
from avos_core.config import validate
from avos_core.errors import AvosError
from avos_core.tasks import load_task_file
from avos_core.types import Action, normalize_yaw
from avos_plugins.airsim import protocol as P

ROOT_CONF = "conf/simulator/airsim.yaml"


def make_sim(port: int, **over):
    node = OmegaConf.load(ROOT_CONF)
    node.port = port
    node.settle_s = 0.0
    node.reconnect_backoff_s = 0.1
    for k, v in over.items():
        node[k] = v
    cls, cfg = validate("simulator", node, "simulator")
    return cls(cfg)


@pytest.fixture
def server():
    with FakeAirSim(world=task_world) as srv:
        yield srv


@pytest.fixture
def tasks(tmp_path):
    return load_task_file(write_published_tasks(tmp_path / "tasks", with_scene_5=True)).tasks


def free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_requests_have_airsim_shapes(server, tasks):
    sim = make_sim(server.port, target_objects_file=str(_objects(tasks)))
    sim.reset(sim.prepare_task(tasks[0]))
    by_method = {}
    for m, p in server.calls:
        by_method.setdefault(m, p)
    pose, ignore, vehicle = by_method["simSetVehiclePose"]
    assert set(pose) == {"position", "orientation"} and (ignore, vehicle) == (True, "")
    assert pose["position"] == {"x_val": 0.0, "y_val": -20.0, "z_val": -5.0}  # the task file's NED numbers
    assert pose["orientation"] == {"w_val": 1.0, "x_val": 0.0, "y_val": 0.0, "z_val": 0.0}
    reqs, vehicle, external = by_method["simGetImages"]
    assert reqs == [{"camera_name": "0", "image_type": 0, "pixels_as_float": False, "compress": True},
                    {"camera_name": "0", "image_type": 1, "pixels_as_float": True, "compress": False}]
    assert (vehicle, external) == ("", False)
    assert by_method["simGetCameraInfo"] == ["0", "", False]
    seg_calls = [p for m, p in server.calls if m == "simSetSegmentationObjectID"]
    assert seg_calls == [[".*", 0, True], ["TargetCar_1", 255, True]]
    sim.close()


def _objects(tasks):
    return tasks[0].source.replace("tasks.json", "objects.json")


def test_episode_frames_intrinsics_and_segmentation_oracle(server, tasks):
    sim = make_sim(server.port, target_objects_file=_objects(tasks))
    task = sim.prepare_task(tasks[0])
    # scene record read in the flipped frame: ENU x = -(record y), y = record x, z = record z
    assert (task.scene.x_min, task.scene.x_max, task.scene.y_min, task.scene.y_max) == (-40, -10, -40, 60)
    obs = sim.reset(task)
    assert (obs.pose.x, obs.pose.y, obs.pose.z, obs.pose.yaw) == (-20.0, 0.0, 5.0, 90.0)
    assert (obs.intrinsics.fx, obs.intrinsics.cx, obs.intrinsics.cy) == pytest.approx((32.0, 32.0, 24.0))  # 90 deg, 64x48
    assert obs.rgb.shape == (48, 64, 3) and obs.depth.dtype == np.float32
    assert not hasattr(obs, "segmentation") and sim.privileged_frame() is None  # the target-only ids stay the oracle's
    # the car is 30 m ahead: the centre pixel row below the horizon sees the ground, far pixels the sky (clipped)
    assert obs.depth.max() == 100.0 and 6.0 < obs.depth[-1, 32] < 8.0
    assert np.array_equal(obs.rgb[0, -1], [135, 190, 235])  # sky colour of the double, PNG-decoded to RGB
    assert not sim.target_visible()  # too few pixels from 30 m at 64x48
    out = sim.step(Action.GO_FORWARD)
    assert out.moved and out.observation.pose.y == pytest.approx(10.0)
    assert server.world.position == pytest.approx((10.0, -20.0, -5.0))  # NED north
    sim.step(Action.GO_FORWARD)
    assert sim.target_visible()
    sim.step(Action.TURN_LEFT)  # ENU left = NED yaw -90 (west)
    assert sim.vehicle.yaw == 180.0 and not sim.target_visible()
    sim.close()


def test_palette_oracle_counts_only_the_target_colour(server, tasks, tmp_path):
    pal = write_palette(tmp_path / "seg_rgbs.txt")
    sim = make_sim(server.port, target_objects_file=_objects(tasks), segmentation_palette=str(pal))
    sim.reset(sim.prepare_task(tasks[0]))
    sim.step(Action.GO_FORWARD)
    sim.step(Action.GO_FORWARD)
    assert sim.target_visible()
    req = [p for m, p in server.calls if m == "simGetImages"][-1][0]
    assert req == [{"camera_name": "0", "image_type": 5, "pixels_as_float": False, "compress": True}]
    sim.target_color = P.load_palette(pal)[254]  # the colour of an id no mesh has
    assert not sim.target_visible()
    sim.close()


def test_depth_oracle_without_a_mesh_name(server, tasks):
    sim = make_sim(server.port)
    task = sim.prepare_task(tasks[0])
    assert sim.visibility_mode(task) == "depth"
    sim.reset(task)
    assert sim.target_visible()  # the target point projects into the view, nothing in front
    server.world.add(Box("Wall", (15, -30, -20), (16, -10, 0), (1, 2, 3)))
    sim.step(Action.GO_UP)
    assert not sim.target_visible()  # now a wall stands between
    assert not any(m == "simSetSegmentationObjectID" for m in server.methods())
    sim.close()


def test_yaw_units_auto_reads_the_radian_copy(server, tasks):
    sim = make_sim(server.port)
    t1, t2, t3 = (sim.prepare_task(t) for t in tasks[:3])
    assert t1.start_pose.yaw == 90.0 and t2.start_pose.yaw == 0.0  # degrees: north, east
    assert t3.start_pose.yaw == pytest.approx(0.0)  # 1.5708 rad = 90 degrees = east
    assert tasks[2].start_pose.yaw == pytest.approx(90 - 1.5707963)  # what the loader read
    assert sim.prepare_task(t3).start_pose == t3.start_pose  # preparing twice changes nothing
    name = tasks[2].source.rsplit("/", 1)[-1]
    sim_deg = make_sim(server.port, yaw_units_by_file={name: "degrees"})
    assert sim_deg.prepare_task(tasks[2]).start_pose.yaw == tasks[2].start_pose.yaw
    sim_stem = make_sim(server.port, yaw_units="radians", yaw_units_by_file={"tasks": "degrees"})
    assert sim_stem.prepare_task(tasks[2]).start_pose.yaw == tasks[2].start_pose.yaw
    sim_rad = make_sim(server.port, yaw_units="radians")
    assert sim_rad.prepare_task(tasks[1]).start_pose.yaw == pytest.approx(normalize_yaw(90 - math.degrees(90)))
    with pytest.raises(AvosError, match="yaw_units_by_file.x.json='grads'; valid: auto, degrees, radians"):
        make_sim(server.port, yaw_units_by_file={"x.json": "grads"})


def test_scene_without_record_needs_one_in_config(server, tasks):
    sim = make_sim(server.port)
    why = sim.check_task(tasks[3])
    assert why.startswith("scene 5 has no scene record") and "simulator.scenes" in why and "dataset.scene" in why
    with pytest.raises(AvosError, match="task 4: scene 5 has no scene record"):
        sim.prepare_task(tasks[3])
    rec = {"x_min": -50, "x_max": 50, "y_min": -60, "y_max": 20, "z_min": -40, "z_max": -1, "step_x": 5, "step_z": 2,
           "frame": "airsim_ned"}
    sim = make_sim(server.port, scenes={"5": rec})
    assert sim.check_task(tasks[3]) is None
    t = sim.prepare_task(tasks[3])
    assert (t.scene.x_min, t.scene.x_max, t.scene.y_min, t.scene.y_max, t.scene.z_min, t.scene.z_max) == \
        (-60, 20, -50, 50, 1, 40)
    assert t.scene.step_x == 5 and t.view().scene == t.scene  # the agent gets the supplied record
    with pytest.raises(AvosError, match="invalid config simulator.scenes.5: lacks step_z; valid: a mapping with"):
        make_sim(server.port, scenes={"5": {k: v for k, v in rec.items() if k != "step_z"}})
    for bad, why in (({"x_min": float("nan")}, "field\\(s\\) x_min must be finite numbers"), ({"step_x": -5}, "field\\(s\\) step_x must be > 0")):
        with pytest.raises(AvosError, match=f"invalid config simulator.scenes.5: {why}"):
            make_sim(server.port, scenes={"5": {**rec, **bad}})


def test_out_of_bounds_and_collision_refusals(server, tasks):
    sim = make_sim(server.port, collisions="refuse", collision_wait_s=0.3)
    sim.reset(sim.prepare_task(tasks[1]))  # facing east, towards nothing; building A is west-north
    for _ in range(3):
        out = sim.step(Action.GO_DOWN)
    assert out.refused == "out_of_bounds" and not out.moved and sim.vehicle.z == 5.0
    sim.reset(sim.prepare_task(tasks[0]))  # facing north
    sim.step(Action.GO_FORWARD)
    sim.step(Action.GO_FORWARD)
    out = sim.step(Action.GO_FORWARD)  # from NED x 20 to 30 at 5 m height: the car is 2 m tall, free
    assert out.moved
    sim.step(Action.GO_DOWN)  # 0 m? no: z_min is 1; 5 -> 0 is out of bounds
    sim.step(Action.TURN_LEFT)  # face west, building A at NED y -45..-30 and x 10..20: not in line
    sim.step(Action.TURN_RIGHT)
    sim.step(Action.TURN_RIGHT)  # face east
    server.world.add(Box("Wall", (25, -12, -20), (35, -11, 0), (1, 2, 3)))
    before = server.world.position
    out = sim.step(Action.GO_FORWARD)  # east 10 m into the wall
    assert out.refused == "collision" and not out.moved
    assert server.world.position == pytest.approx(before)  # put back where it was
    sim.close()


def test_legacy_api_is_detected(tasks):
    with FakeAirSim(api="legacy", world=task_world) as srv:
        sim = make_sim(srv.port)
        sim.reset(sim.prepare_task(tasks[0]))
        assert sim.api == "legacy"
        assert [p for m, p in srv.calls if m == "simGetImages"][-1][1:] == [""]
        with pytest.raises(AvosError, match="another episode of this run already flies vehicle ''.*runner.concurrency=1"):
            make_sim(srv.port).reset(tasks[0])
        sim.close()
        with pytest.raises(AvosError, match="invalid number of arguments"):
            make_sim(srv.port, api="current").reset(tasks[0])
        with pytest.raises(AvosError, match="external_camera=true needs"):
            make_sim(srv.port, api="legacy", external_camera=True).reset(tasks[0])


def test_connection_refused_is_reported_by_check_task(tasks):
    port = free_port()
    sim = make_sim(port)
    why = sim.check_task(tasks[0])
    assert why.startswith(f"cannot reach AirSim at 127.0.0.1:{port}: connection to 127.0.0.1:{port} refused")
    assert "simulator.host" in why and "firewall" in why and "\n" not in why
    assert make_sim(port, check_connection=False).check_task(tasks[0]) is None


def test_restart_mid_episode_reconnects_and_restores(server, tasks):
    sim = make_sim(server.port, target_objects_file=_objects(tasks), reconnect_attempts=5)
    sim.reset(sim.prepare_task(tasks[0]))
    sim.step(Action.GO_FORWARD)
    sim.step(Action.GO_UP)
    pose_before = server.world.position
    server.stop()
    server.restart_later(0.4)  # a new simulator: pose and segmentation ids forgotten
    out = sim.step(Action.GO_FORWARD)
    assert out.moved and server.restarts == 1 and sim.reconnects >= 1
    after = server.methods()[server.methods().index("ping", len(server.calls) - 12):]
    assert after[:4] == ["ping", "simSetSegmentationObjectID", "simSetSegmentationObjectID", "simSetVehiclePose"]
    restored = [p for m, p in server.calls if m == "simSetVehiclePose"][-2][0]["position"]
    assert (restored["x_val"], restored["y_val"], restored["z_val"]) == pytest.approx(pose_before)
    assert server.world.position == pytest.approx((20.0, -20.0, -10.0))
    assert server.world.seg_ids["TargetCar_1"] == 255
    sim.step(Action.GO_DOWN)  # back to 5 m, 10 m before the car: the oracle sees it on the restarted server
    assert sim.target_visible()
    sim.close()


def test_gone_simulator_gives_up_with_one_line(server, tasks):
    sim = make_sim(server.port, reconnect_attempts=2)
    sim.reset(sim.prepare_task(tasks[0]))
    server.stop()
    t0 = time.monotonic()
    with pytest.raises(AvosError) as e:
        sim.step(Action.GO_FORWARD)
    msg = str(e.value)
    assert "\n" not in msg and "gave up after 2 reconnect attempt(s)" in msg and "refused" in msg, msg
    assert 0.25 < time.monotonic() - t0 < 3.0  # 0.1 + 0.2 s of backoff, then the error


def test_hung_simulator_times_out(server, tasks):
    sim = make_sim(server.port, timeout_s=0.3, reconnect_attempts=1)
    sim.reset(sim.prepare_task(tasks[0]))
    server.hang.add("simGetImages")
    with pytest.raises(AvosError, match=r"simGetImages: no answer from 127.0.0.1:\d+ within 0.3 s; gave up after 1"):
        sim.step(Action.GO_FORWARD)
    server.hang.clear()


def test_object_pose_fills_a_missing_target_position(server, tasks):
    import dataclasses

    sim = make_sim(server.port, target_objects={"1": "TargetCar_1"})
    t = dataclasses.replace(tasks[0], target_position=(float("nan"),) * 3)
    assert sim.check_task(t) is None
    got = sim.prepare_task(t).target_position
    assert got == pytest.approx((-20.0, 32.0, 1.0))  # the box centre, NED (32, -20, -1) in ENU
    sim2 = make_sim(server.port)
    assert "no target position" in sim2.check_task(t)


def test_flip_yz_sends_inverted_axes(server, tasks):
    sim = make_sim(server.port, flip_yz=True, check_connection=False)
    task = sim.prepare_task(tasks[1])  # yaw 90 NED (east)
    api = sim._to_api(task.start_pose)
    assert api["position"] == {"x_val": 0.0, "y_val": 20.0, "z_val": 5.0}
    assert api["orientation"]["z_val"] == pytest.approx(-math.sin(math.radians(45)))
    assert sim._from_api_position((0.0, 20.0, 5.0)) == pytest.approx((task.start_pose.x, task.start_pose.y, task.start_pose.z))


def test_bad_options_fail_on_one_line(server):
    with pytest.raises(AvosError, match=r"simulator.collisions='bounce'; valid: ignore, refuse"):
        make_sim(server.port, collisions="bounce")
    with pytest.raises(AvosError, match="target_objects_file not found"):
        make_sim(server.port, target_objects_file="/nonexistent.json")
    with pytest.raises(AvosError, match="invalid config simulator.nosuch"):
        make_sim(server.port, nosuch=1)


def _fly(sim, task):
    sim.reset(sim.prepare_task(task))
    seen = []
    for a in (Action.GO_FORWARD, Action.GO_FORWARD, Action.TURN_RIGHT, Action.TURN_LEFT, Action.GO_UP, Action.GO_DOWN):
        out = sim.step(a)
        seen.append((out.moved, out.observation.pose, sim.target_visible()))
    return seen


def test_flip_yz_against_a_flipped_build_flies_the_same_episode(tasks):
    """A build whose API frame negates y and z, driven with flip_yz=true, gives the plain build's episode."""
    with FakeAirSim(world=task_world) as plain, FakeAirSim(world=task_world, flip_yz=True) as flipped:
        ref = _fly(make_sim(plain.port, target_objects_file=_objects(tasks)), tasks[0])
        got = _fly(make_sim(flipped.port, target_objects_file=_objects(tasks), flip_yz=True), tasks[0])
        assert [v for _, _, v in ref] == [v for _, _, v in got] and any(v for _, _, v in ref)
        for (m1, p1, _), (m2, p2, _) in zip(ref, got):
            assert m1 == m2 and p1.position == pytest.approx(p2.position) and p1.yaw == pytest.approx(p2.yaw)
            assert p1.pitch == pytest.approx(p2.pitch, abs=1e-6)
        assert flipped.world.position == pytest.approx(plain.world.position)
        sent = [p for m, p in flipped.calls if m == "simSetVehiclePose"][0][0]["position"]
        assert sent == {"x_val": 0.0, "y_val": 20.0, "z_val": 5.0}  # y and z negated on the wire
    with FakeAirSim(world=task_world, flip_yz=True) as flipped:
        wrong = _fly(make_sim(flipped.port, target_objects_file=_objects(tasks)), tasks[0])
        assert not any(v for _, _, v in wrong)  # without the option the UAV flies underground, off the target


def test_pause_physics_and_external_cameras_are_sent(server, tasks):
    sim = make_sim(server.port, pause_physics=True, external_camera=True, camera="0")
    sim.reset(sim.prepare_task(tasks[0]))
    assert ("simPause", [True]) in server.calls and server.world.paused
    assert [p for m, p in server.calls if m == "simGetImages"][-1][1:] == ["", True]
    assert [p for m, p in server.calls if m == "simGetCameraInfo"][-1] == ["0", "", True]
    sim.close()


def test_camera_pitch_comes_from_the_image_and_a_sideways_camera_is_refused(tasks):
    with FakeAirSim(world=task_world, camera_pitch={"0": -30.0}) as srv:
        sim = make_sim(srv.port)
        obs = sim.reset(sim.prepare_task(tasks[0]))
        assert obs.pose.pitch == pytest.approx(-30.0) and sim.vehicle.pitch == 0.0
        sim.step(Action.GO_FORWARD)
        assert sim.vehicle.pitch == 0.0  # the mount pitch does not leak into the commanded pose
        sim.close()
    with FakeAirSim(world=task_world, camera_yaw={"1": -45.0}, camera_pitch={"1": 0.0}) as srv:
        sim = make_sim(srv.port, camera="1")
        with pytest.raises(AvosError, match="camera '1' faces 45 degrees off the UAV's heading.*Yaw 0 in settings.json"):
            sim.reset(sim.prepare_task(tasks[0]))
        sim.close()
