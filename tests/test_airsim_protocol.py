"""The airsim plugin's building blocks: frames, AirSim type maps, image decoding, the msgpack-rpc client."""
import math
import socket
import threading
import time

import cv2
import msgpack
import numpy as np
import pytest

from airsim_server import FakeAirSim, write_palette
from avos_core.errors import AvosError
from avos_core.frames import (enu_to_ned, enu_yaw_to_ned, flip_yz, flip_yz_quaternion, ned_quaternion, ned_to_enu,
                              ned_yaw_pitch, ned_yaw_to_enu)
from avos_plugins.airsim import protocol as P
from avos_plugins.airsim.rpc import MsgpackRpcClient, RpcConnectionError, RpcProtocolError, RpcRemoteError, RpcTimeout

RNG = np.random.default_rng(3)


def test_positions_and_yaws_round_trip_ned_enu():
    pts = RNG.uniform(-5000, 5000, size=(50, 3))
    for p in pts:
        assert np.allclose(ned_to_enu(*enu_to_ned(*p)), p) and np.allclose(enu_to_ned(*ned_to_enu(*p)), p)
    # NED north (x) is ENU y; NED down is ENU -z
    assert ned_to_enu(1, 2, -3) == (2.0, 1.0, 3.0)
    for yaw in RNG.uniform(-180, 180, 50):
        assert math.isclose(math.cos(math.radians(ned_yaw_to_enu(enu_yaw_to_ned(yaw)) - yaw)), 1.0)
    assert ned_yaw_to_enu(0) == 90.0 and ned_yaw_to_enu(90) == 0.0  # north -> ENU 90, east -> ENU 0


def test_quaternions_round_trip_and_match_airsim_convention():
    for yaw, pitch in zip(RNG.uniform(-179, 179, 40), RNG.uniform(-80, 80, 40)):
        q = ned_quaternion(yaw, pitch)
        assert math.isclose(sum(c * c for c in q), 1.0)
        y2, p2 = ned_yaw_pitch(*q)
        assert math.isclose(y2, yaw, abs_tol=1e-9) and math.isclose(p2, pitch, abs_tol=1e-9)
    # AirSim's to_quaternion(pitch, roll, yaw) for yaw only / pitch only
    h = math.radians(30) / 2
    assert np.allclose(ned_quaternion(30, 0), (math.cos(h), 0, 0, math.sin(h)))
    assert np.allclose(ned_quaternion(0, 30), (math.cos(h), 0, math.sin(h), 0))


def test_ue5_flip_is_its_own_inverse_and_mirrors_yaw():
    p = (12.5, -3.0, -7.0)
    assert flip_yz(*flip_yz(*p)) == p and flip_yz(*p) == (12.5, 3.0, 7.0)
    q = ned_quaternion(40, 10)
    assert flip_yz_quaternion(*flip_yz_quaternion(*q)) == q
    yaw, pitch = ned_yaw_pitch(*flip_yz_quaternion(*q))
    assert math.isclose(yaw, -40, abs_tol=1e-9) and math.isclose(pitch, -10, abs_tol=1e-9)


def test_type_maps_have_airsim_field_names():
    pose = P.pose((1, 2, 3), (1, 0, 0, 0))
    assert set(pose) == {"position", "orientation"}
    assert set(pose["position"]) == {"x_val", "y_val", "z_val"}
    assert set(pose["orientation"]) == {"w_val", "x_val", "y_val", "z_val"}
    req = P.image_request(0, P.DEPTH_PLANAR, True, False)
    assert req == {"camera_name": "0", "image_type": 1, "pixels_as_float": True, "compress": False}
    assert P.decode_pose(pose) == ((1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))
    with pytest.raises(AvosError, match="orientation"):
        P.decode_pose({"position": pose["position"]})


def _resp(**kw):
    base = {"image_data_uint8": b"", "image_data_float": [], "width": 4, "height": 3, "compress": False,
            "pixels_as_float": False, "message": "", "image_type": 0}
    base.update(kw)
    return base


def test_decode_png_and_raw_color_images():
    rgb = RNG.integers(0, 255, size=(3, 4, 3), dtype=np.uint8)
    png = cv2.imencode(".png", rgb[:, :, ::-1])[1].tobytes()
    assert np.array_equal(P.decode_color(_resp(image_data_uint8=png, compress=True), "Scene"), rgb)
    raw_bgr = rgb[:, :, ::-1].tobytes()
    assert np.array_equal(P.decode_color(_resp(image_data_uint8=raw_bgr), "Scene"), rgb)
    assert np.array_equal(P.decode_color(_resp(image_data_uint8=rgb.tobytes()), "Scene", raw_bgr=False), rgb)
    rgba = np.concatenate([rgb[:, :, ::-1], np.full((3, 4, 1), 255, np.uint8)], axis=2)  # older builds: 4 channels
    assert np.array_equal(P.decode_color(_resp(image_data_uint8=rgba.tobytes()), "Scene"), rgb)
    as_list = list(raw_bgr)  # a server that packs the bytes as an array of ints
    assert np.array_equal(P.decode_color(_resp(image_data_uint8=as_list), "Scene"), rgb)
    with pytest.raises(AvosError, match="expected 4x3x3"):
        P.decode_color(_resp(image_data_uint8=b"\x00" * 5), "Scene")
    with pytest.raises(AvosError, match="not a decodable PNG"):
        P.decode_color(_resp(image_data_uint8=b"junk", compress=True), "Scene")


def test_decode_float_depth_and_empty_images():
    d = RNG.uniform(0, 120, size=(3, 4)).astype(np.float32)
    out = P.decode_float(_resp(image_data_float=d.ravel().tolist(), pixels_as_float=True), "DepthPlanar")
    assert out.dtype == np.float32 and np.array_equal(out, d)
    with pytest.raises(AvosError, match="11 floats, expected 4x3"):
        P.decode_float(_resp(image_data_float=[0.0] * 11), "DepthPlanar")
    with pytest.raises(AvosError, match="empty Scene image.*no camera"):
        P.decode_color(_resp(width=0, height=0, message="no camera"), "Scene")


def test_palette_file_and_target_masks(tmp_path):
    pal = P.load_palette(write_palette(tmp_path / "seg_rgbs.txt"))
    assert len(pal) == 256 and pal[0] == (0, 0, 0) and len(set(pal.values())) == 256
    seg = np.zeros((2, 3, 3), np.uint8)
    seg[0, 1] = pal[7]
    seg[1, 2] = pal[9]
    assert P.target_mask(seg, pal[7], (0, 0, 0)).sum() == 1
    assert P.target_mask(seg, None, (0, 0, 0)).sum() == 2
    (tmp_path / "bad.txt").write_text("0 [0, 0, 0]\nnonsense\n")
    with pytest.raises(AvosError, match="line 2"):
        P.load_palette(tmp_path / "bad.txt")


# ---------------------------------------------------------------------------- rpc client

@pytest.fixture
def server():
    with FakeAirSim() as srv:
        yield srv


def test_rpc_call_framing_and_results(server):
    with MsgpackRpcClient("127.0.0.1", server.port, timeout=5) as c:
        assert c.call("ping") is True
        assert c.call("getServerVersion") == 1
        assert c.call("simSetSegmentationObjectID", "TargetCar.*", 7, True) is True
        assert server.calls[-1] == ("simSetSegmentationObjectID", ["TargetCar.*", 7, True])


def test_rpc_remote_errors_keep_the_connection(server):
    with MsgpackRpcClient("127.0.0.1", server.port, timeout=5) as c:
        with pytest.raises(RpcRemoteError, match="invalid number of arguments. Expected: 3, got: 2"):
            c.call("simGetImages", [], "")
        with pytest.raises(RpcRemoteError, match="could not find function 'noSuchCall'"):
            c.call("noSuchCall")
        assert c.connected and c.call("ping") is True


def test_rpc_connection_refused_is_one_clear_line():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens on this port now
    with pytest.raises(RpcConnectionError) as e:
        MsgpackRpcClient("127.0.0.1", port, connect_timeout=1).call("ping")
    assert str(e.value) == f"connection to 127.0.0.1:{port} refused (nothing listens there)"


def test_rpc_timeout_closes_the_connection_and_next_call_works(server):
    server.hang.add("simGetImages")
    with MsgpackRpcClient("127.0.0.1", server.port, timeout=0.3) as c:
        t0 = time.monotonic()
        with pytest.raises(RpcTimeout, match=r"simGetImages: no answer from 127.0.0.1:\d+ within 0.3 s"):
            c.call("simGetImages", [], "", False)
        assert 0.25 < time.monotonic() - t0 < 2.0
        assert not c.connected
        assert c.call("ping") is True  # reconnects on the next call


def test_rpc_server_crash_mid_call_is_a_connection_error(server):
    server.on_call = lambda m, p: server.stop() if m == "simGetVehiclePose" else None
    with MsgpackRpcClient("127.0.0.1", server.port, timeout=5) as c:
        c.call("ping")
        with pytest.raises(RpcConnectionError, match="closed the connection|lost"):
            c.call("simGetVehiclePose", "")


def test_rpc_skips_stale_responses_and_notifications():
    """A response to an older id (or a notification) before ours is not taken as our answer."""
    lst = socket.socket()
    lst.bind(("127.0.0.1", 0))
    lst.listen(1)

    def serve():
        conn, _ = lst.accept()
        unpacker = msgpack.Unpacker(raw=False)
        unpacker.feed(conn.recv(4096))
        _, msgid, method, params = next(unpacker)
        conn.sendall(msgpack.packb([2, "event", []]) + msgpack.packb([1, msgid + 100, None, "stale"])
                     + msgpack.packb([1, msgid, None, {"echo": params}]))
        time.sleep(0.2)
        conn.close()

    threading.Thread(target=serve, daemon=True).start()
    with MsgpackRpcClient("127.0.0.1", lst.getsockname()[1], timeout=3) as c:
        assert c.call("echo", 1, "two", b"\x00\xff") == {"echo": [1, "two", b"\x00\xff"]}
    lst.close()


def test_rpc_wrong_service_is_named():
    """An HTTP server on the port: its reply is not msgpack-rpc, and the message says so at once."""
    lst = socket.socket()
    lst.bind(("127.0.0.1", 0))
    lst.listen(1)

    def serve():
        conn, _ = lst.accept()
        conn.recv(4096)
        conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n")
        time.sleep(0.5)
        conn.close()

    threading.Thread(target=serve, daemon=True).start()
    t0 = time.monotonic()
    with MsgpackRpcClient("127.0.0.1", lst.getsockname()[1], timeout=5) as c:
        with pytest.raises(RpcProtocolError, match="not a msgpack-rpc message .is this AirSim's RPC port"):
            c.call("ping")
    assert time.monotonic() - t0 < 2
    lst.close()


IMAGE_RESPONSE_KEYS = {"image_data_uint8", "image_data_float", "camera_position", "camera_orientation", "time_stamp",
                       "message", "pixels_as_float", "compress", "width", "height", "image_type"}


@pytest.mark.parametrize("api", ["legacy", "current"])
def test_double_answers_with_airsim_shapes(api):
    """The double's answers carry AirSim's fields and msgpack types: bin image bytes, float32 real_T."""
    with FakeAirSim(api=api) as srv, MsgpackRpcClient("127.0.0.1", srv.port) as c:
        extra = [False] if api == "current" else []
        reqs = [P.image_request("0", P.SCENE, False, True), P.image_request("0", P.DEPTH_PLANAR, True, False)]
        scene, depth = c.call("simGetImages", reqs, "", *extra)
        keys = IMAGE_RESPONSE_KEYS | ({"camera_name"} if api == "current" else set())
        assert set(scene) == keys and set(depth) == keys
        assert isinstance(scene["image_data_uint8"], bytes) and scene["image_data_uint8"][:4] == b"\x89PNG"
        assert all(np.float32(v) == v for v in depth["image_data_float"][:100])
        assert set(scene["camera_position"]) == {"x_val", "y_val", "z_val"}
        assert set(scene["camera_orientation"]) == {"w_val", "x_val", "y_val", "z_val"}
        info = c.call("simGetCameraInfo", "0", "", *extra)
        assert set(info) == {"pose", "fov", "proj_mat"} and len(info["proj_mat"]["matrix"]) == 4
        col = c.call("simGetCollisionInfo", "")
        assert set(col) == {"has_collided", "penetration_depth", "time_stamp", "normal", "impact_point", "position",
                            "object_name", "object_id"}
        with pytest.raises(RpcRemoteError, match="std::bad_cast .Pose has keys"):
            c.call("simSetVehiclePose", {"position": {"x_val": 0, "y_val": 0, "z_val": 0}}, True, "")
