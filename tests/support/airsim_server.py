"""A loopback test double of AirSim's msgpack-rpc server, for the `airsim` adapter's tests.

It speaks the msgpack-rpc framing ([0, msgid, method, params] -> [1, msgid, error, result]),
checks argument counts and struct shapes the way AirSim's rpclib server would reject them
(same error wording), and answers with AirSim's types (RpcLibAdaptorsBase.hpp field names;
real_T as float32, image bytes as msgpack bin). The world is NED metres: a ground plane at
z = 0 and a few named boxes, rendered with numpy ray casting into Scene (colour), DepthPlanar
(float) and Segmentation (palette colour of each mesh's id) images.

Faults for tests: `stop()` drops every connection and the listener (a crash), `start()` brings a
fresh simulator back on the same port (a restart), `delay` / `hang` make calls slow or silent,
`on_call` runs a callback per call (e.g. to kill the server mid-episode).

Run by hand: ``python tests/support/airsim_server.py --port 41451``.
"""
from __future__ import annotations

import argparse
import math
import re
import socket
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import cv2
import msgpack
import numpy as np

NAN = float("nan")


@dataclass
class Box:
    name: str
    lo: tuple[float, float, float]  # NED min corner
    hi: tuple[float, float, float]  # NED max corner
    rgb: tuple[int, int, int]


# a ground plane (z = 0) and three boxes north of the origin; the UAV starts at (0, 0, -5)
DEFAULT_WORLD = [
    Box("Building_A", (10.0, 15.0, -15.0), (20.0, 30.0, 0.0), (200, 180, 150)),
    Box("TargetCar_1", (30.0, -2.0, -2.0), (34.0, 2.0, 0.0), (200, 30, 30)),
    Box("Tree_7", (-20.0, -10.0, -6.0), (-18.0, -8.0, 0.0), (40, 140, 40)),
]
GROUND = "Ground_Plane"


def palette(n: int = 256) -> np.ndarray:
    """Segmentation id -> RGB (id 0 black, the others distinct); this double's own table."""
    rng = np.random.default_rng(20240917)
    cols = rng.integers(16, 256, size=(n, 3)).astype(np.uint8)
    cols[0] = 0
    for i in range(1, n):  # make every colour unique
        while any(np.array_equal(cols[i], cols[j]) for j in range(i)):
            cols[i] = rng.integers(16, 256, size=3)
    return cols


PALETTE = palette()


def write_palette(path: Path) -> Path:
    """The palette in AirSim's seg_rgbs.txt layout (``ID<TAB>[R, G, B]``)."""
    path.write_text("".join(f"{i}\t[{r}, {g}, {b}]\n" for i, (r, g, b) in enumerate(PALETTE.tolist())))
    return path


def quat_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


def quat_matrix(q) -> np.ndarray:
    w, x, y, z = q
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def pitch_quat(deg: float):
    h = math.radians(deg) / 2
    return (math.cos(h), 0.0, math.sin(h), 0.0)


class BadCall(Exception):
    """An error answer, worded as AirSim's rpclib server words it."""


def _arity(name: str, expected: int, got: int) -> BadCall:
    return BadCall(f"rpclib: client error C0002: Function '{name}' was called with an invalid number of arguments. "
                   f"Expected: {expected}, got: {got}")


def _bad_cast(name: str, got: int, why: str) -> BadCall:
    return BadCall(f"rpclib: function '{name}' (called with {got} arg(s)) threw an exception. "
                   f"The exception is: std::bad_cast ({why})")


def _check_map(name: str, n: int, value: Any, keys: tuple[str, ...], what: str) -> dict:
    if not isinstance(value, dict):
        raise _bad_cast(name, n, f"{what} is {type(value).__name__}, not a map")
    if set(value) != set(keys):
        raise _bad_cast(name, n, f"{what} has keys {sorted(value)}, expected {sorted(keys)}")
    return value


def _num(name: str, n: int, v: Any, what: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _bad_cast(name, n, f"{what} is {type(v).__name__}")
    return float(v)


def _parse_pose(name: str, n: int, value: Any):
    d = _check_map(name, n, value, ("position", "orientation"), "Pose")
    p = _check_map(name, n, d["position"], ("x_val", "y_val", "z_val"), "Pose.position")
    q = _check_map(name, n, d["orientation"], ("w_val", "x_val", "y_val", "z_val"), "Pose.orientation")
    return (tuple(_num(name, n, p[k], f"position.{k}") for k in ("x_val", "y_val", "z_val")),
            tuple(_num(name, n, q[k], f"orientation.{k}") for k in ("w_val", "x_val", "y_val", "z_val")))


def _typed(name: str, n: int, v: Any, t: type, what: str) -> Any:
    if t is float:
        return _num(name, n, v, what)
    if t is int and isinstance(v, bool) or not isinstance(v, t):
        raise _bad_cast(name, n, f"{what} is {type(v).__name__}, expected {t.__name__}")
    return v


def vec(p) -> dict:
    return {"x_val": float(p[0]), "y_val": float(p[1]), "z_val": float(p[2])}


def quat(q) -> dict:
    return {"w_val": float(q[0]), "x_val": float(q[1]), "y_val": float(q[2]), "z_val": float(q[3])}


@dataclass
class World:
    """Simulator state; a restart makes a new one."""

    boxes: list[Box] = field(default_factory=lambda: list(DEFAULT_WORLD))
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    paused: bool = False
    seg_ids: dict[str, int] = field(default_factory=dict)
    collision: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        # AirSim gives meshes non-zero default ids; here a fixed spread
        names = [GROUND] + [b.name for b in self.boxes]
        self.seg_ids = {n: (37 * i + 11) % 255 + 1 for i, n in enumerate(names)}
        self.collision = {"has_collided": False, "penetration_depth": 0.0, "time_stamp": 0,
                          "normal": vec((0, 0, 0)), "impact_point": vec((0, 0, 0)), "position": vec((0, 0, 0)),
                          "object_name": "", "object_id": -1}

    def add(self, box: Box, seg_id: int = 200) -> None:
        self.boxes.append(box)
        self.seg_ids[box.name] = seg_id

    def blocked(self, p: np.ndarray, margin: float = 0.5) -> Optional[Box]:
        for b in self.boxes:
            if np.all(p >= np.array(b.lo) - margin) and np.all(p <= np.array(b.hi) + margin):
                return b
        return None


class FakeAirSim:
    """The server. `api="current"` takes AirSim 1.8 / Colosseum signatures, `"legacy"` the older ones."""

    def __init__(self, port: int = 0, api: str = "current", width: int = 64, height: int = 48, fov: float = 90.0,
                 camera_pitch: dict[str, float] | None = None, world: Callable[[], World] = World,
                 flip_yz: bool = False, camera_yaw: dict[str, float] | None = None):
        self.api, self.width, self.height, self.fov = api, width, height, fov
        self.flip_yz = flip_yz  # a UE5-style build: its API frame has y and z negated relative to the world
        self.camera_pitch = {"0": 0.0, "3": -90.0, **(camera_pitch or {})}
        self.camera_yaw = dict(camera_yaw or {})  # mount yaw (degrees) per camera, 0 when absent
        self.make_world = world
        self.world = world()
        self.port = port
        self.calls: list[tuple[str, list]] = []
        self.delay: dict[str, float] = {}
        self.hang: set[str] = set()
        self.on_call: Optional[Callable[[str, list], None]] = None
        self.restarts = 0
        self._listener: Optional[socket.socket] = None
        self._conns: list[socket.socket] = []
        self._lock = threading.Lock()
        self._stopped = threading.Event()

    # ------------------------------------------------------------------ lifecycle
    def start(self, fresh: bool = False) -> "FakeAirSim":
        if fresh:
            self.world = self.make_world()
            self.restarts += 1
        s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", self.port))
        s.listen(8)
        self.port = s.getsockname()[1]
        self._listener = s
        self._stopped.clear()
        threading.Thread(target=self._accept, args=(s,), daemon=True).start()
        return self

    def stop(self) -> None:
        """Crash: close the listener and every connection at once."""
        self._stopped.set()
        with self._lock:
            listener, self._listener = self._listener, None
            conns, self._conns = self._conns, []
        if listener is not None:
            try:
                listener.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            listener.close()
        for c in conns:
            try:
                c.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            c.close()

    def restart_later(self, delay_s: float) -> threading.Thread:
        t = threading.Thread(target=lambda: (time.sleep(delay_s), self.start(fresh=True)), daemon=True)
        t.start()
        return t

    def __enter__(self) -> "FakeAirSim":
        return self.start() if self._listener is None else self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    def methods(self) -> list[str]:
        return [m for m, _ in self.calls]

    # ------------------------------------------------------------------ transport
    def _accept(self, listener: socket.socket) -> None:
        while not self._stopped.is_set():
            try:
                conn, _ = listener.accept()
            except OSError:
                return
            with self._lock:
                if self._listener is not listener:
                    conn.close()
                    return
                self._conns.append(conn)
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        unpacker = msgpack.Unpacker(raw=False)
        packer = msgpack.Packer(use_bin_type=True, use_single_float=True)  # AirSim's real_T is float
        try:
            while True:
                data = conn.recv(1 << 16)
                if not data:
                    return
                unpacker.feed(data)
                for msg in unpacker:
                    if not (isinstance(msg, list) and len(msg) == 4 and msg[0] == 0 and isinstance(msg[2], str)
                            and isinstance(msg[3], list)):
                        return  # not a msgpack-rpc request: rpclib drops the session
                    _, msgid, method, params = msg
                    self.calls.append((method, params))
                    if self.on_call is not None:
                        self.on_call(method, params)
                    if method in self.hang:
                        self._stopped.wait()
                        return
                    if self.delay.get(method):
                        time.sleep(self.delay[method])
                    try:
                        result, error = self._dispatch(method, params), None
                    except BadCall as exc:
                        result, error = None, str(exc)
                    conn.sendall(packer.pack([1, msgid, error, result]))
        except OSError:
            return
        finally:
            conn.close()

    # ------------------------------------------------------------------ API
    def _dispatch(self, name: str, params: list) -> Any:
        cam_args = 3 if self.api == "current" else 2
        table: dict[str, tuple[tuple[type, ...], Callable]] = {
            "ping": ((), lambda: True),
            "getServerVersion": ((), lambda: 1),
            "getMinRequiredClientVersion": ((), lambda: 1),
            "simPause": ((bool,), self._pause),
            "simIsPaused": ((), lambda: self.world.paused),
            "simSetVehiclePose": ((dict, bool, str), self._set_pose),
            "simGetVehiclePose": ((str,), lambda v: self._pose_out(self.world.position, self.world.orientation)),
            "simGetImages": ((list, str, bool)[:cam_args], self._images),
            "simGetCameraInfo": ((str, str, bool)[:cam_args], self._camera_info),
            "simGetCollisionInfo": ((str,), lambda v: dict(self.world.collision)),
            "simGetObjectPose": ((str,), self._object_pose),
            "simSetSegmentationObjectID": ((str, int, bool), self._set_seg),
            "simListSceneObjects": ((str,), lambda rx: [n for n in self.world.seg_ids if re.fullmatch(rx, n, re.I)]),
        }
        if name not in table:
            raise BadCall(f"rpclib: server could not find function '{name}' with argument count {len(params)}.")
        types, fn = table[name]
        if len(params) != len(types):
            raise _arity(name, len(types), len(params))
        for i, (v, t) in enumerate(zip(params, types)):
            if t is not dict:
                _typed(name, len(params), v, t, f"argument {i + 1}")
        return fn(*params)

    def _flip(self, pos, q):
        """World <-> API frame (the flip is its own inverse)."""
        if not self.flip_yz:
            return tuple(pos), tuple(q)
        return (pos[0], -pos[1], -pos[2]), (q[0], q[1], -q[2], -q[3])

    def _pose_out(self, pos, q) -> dict:
        pos, q = self._flip(pos, q)
        return {"position": vec(pos), "orientation": quat(q)}

    def _pause(self, on: bool) -> None:
        self.world.paused = on

    def _set_pose(self, pose: Any, ignore_collision: bool, vehicle: str) -> None:
        self._vehicle(vehicle, "simSetVehiclePose", 3)
        pos, q = self._flip(*_parse_pose("simSetVehiclePose", 3, pose))
        w = self.world
        new = np.array(pos)
        if not ignore_collision:
            start = np.array(w.position)
            for s in np.linspace(0.0, 1.0, 41)[1:]:
                p = start + s * (new - start)
                hit = w.blocked(p)
                if hit is not None:
                    w.collision.update(has_collided=True, time_stamp=time.time_ns(), object_name=hit.name,
                                       object_id=w.seg_ids[hit.name], position=vec(p), impact_point=vec(p))
                    new = start + (s - 1.0 / 40) * (new - start)
                    break
        w.position, w.orientation = tuple(float(v) for v in new), q

    def _vehicle(self, vehicle: str, name: str, n: int) -> None:
        if vehicle not in ("", "Drone1"):
            raise BadCall(f"rpclib: function '{name}' (called with {n} arg(s)) threw an exception. "
                          f"The exception is: Vehicle API for '{vehicle}' is not available.")

    def _cam_pose(self, camera: str):
        h = math.radians(self.camera_yaw.get(camera, 0.0)) / 2
        mount = quat_mul((math.cos(h), 0.0, 0.0, math.sin(h)), pitch_quat(self.camera_pitch[camera]))
        q = quat_mul(self.world.orientation, mount)
        return self.world.position, q

    def _camera(self, camera: str, name: str, n: int) -> None:
        if camera not in self.camera_pitch:
            raise BadCall(f"rpclib: function '{name}' (called with {n} arg(s)) threw an exception. "
                          f"The exception is: Camera with name '{camera}' doesn't exist")

    def _camera_info(self, camera: str, vehicle: str, external: bool = False) -> dict:
        n = 3 if self.api == "current" else 2
        self._vehicle(vehicle, "simGetCameraInfo", n)
        self._camera(camera, "simGetCameraInfo", n)
        pos, q = self._cam_pose(camera)
        f = (self.width / 2) / math.tan(math.radians(self.fov) / 2)
        proj = [[f, 0.0, self.width / 2, 0.0], [0.0, f, self.height / 2, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0]]
        return {"pose": self._pose_out(pos, q), "fov": float(self.fov),
                "proj_mat": {"matrix": proj}}

    def _object_pose(self, name: str) -> dict:
        for b in self.world.boxes:
            if re.fullmatch(name, b.name, re.I):
                c = (np.array(b.lo) + np.array(b.hi)) / 2
                return self._pose_out(c, (1, 0, 0, 0))
        return {"position": vec((NAN, NAN, NAN)), "orientation": quat((NAN, NAN, NAN, NAN))}

    def _set_seg(self, regex: str, object_id: int, is_regex: bool) -> bool:
        if not 0 <= object_id <= 255:
            return False
        hits = [n for n in self.world.seg_ids if (re.fullmatch(regex, n, re.I) if is_regex else n.lower() == regex.lower())]
        for n in hits:
            self.world.seg_ids[n] = object_id
        return bool(hits)

    def render(self, camera: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """RGB uint8, planar depth float32 (metres), segmentation RGB uint8 from the camera's pose."""
        pos, q = self._cam_pose(camera)
        R = quat_matrix(q)  # world-from-camera body (x forward, y right, z down)
        f = (self.width / 2) / math.tan(math.radians(self.fov) / 2)
        v, u = np.mgrid[0:self.height, 0:self.width]
        body = np.stack([np.ones(u.shape), (u + 0.5 - self.width / 2) / f, (v + 0.5 - self.height / 2) / f], -1)
        dirs = body.reshape(-1, 3) @ R.T
        o = np.array(pos)
        n = len(dirs)
        t_hit = np.full(n, np.inf)
        idx = np.full(n, -1)  # -1 sky, 0 ground, i+1 box i
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dirs[:, 2] > 1e-9, -o[2] / dirs[:, 2], np.inf)  # ground z = 0, NED z down
            ok = (t > 0) & (t < t_hit)
            t_hit[ok], idx[ok] = t[ok], 0
            for i, b in enumerate(self.world.boxes):
                t1, t2 = (np.array(b.lo) - o) / dirs, (np.array(b.hi) - o) / dirs
                tn = np.nanmax(np.minimum(t1, t2), axis=1)
                tf = np.nanmin(np.maximum(t1, t2), axis=1)
                ok = (tf >= np.maximum(tn, 0)) & (tn > 0) & (tn < t_hit)
                t_hit[ok], idx[ok] = tn[ok], i + 1
        depth = np.where(np.isfinite(t_hit), t_hit, 65504.0).astype(np.float32)  # body x = 1: t is planar depth
        colors = np.array([(135, 190, 235), (90, 90, 90)] + [b.rgb for b in self.world.boxes], np.uint8)
        rgb = colors[idx + 1]
        names = [GROUND] + [b.name for b in self.world.boxes]
        ids = np.array([0] + [self.world.seg_ids[nm] for nm in names])
        seg = PALETTE[ids[idx + 1]]
        shape = (self.height, self.width)
        return rgb.reshape(*shape, 3), depth.reshape(shape), seg.reshape(*shape, 3)

    def _images(self, requests: list, vehicle: str, external: bool = False) -> list:
        n = 3 if self.api == "current" else 2
        self._vehicle(vehicle, "simGetImages", n)
        out, renders = [], {}
        for r in requests:
            r = _check_map("simGetImages", n, r, ("camera_name", "image_type", "pixels_as_float", "compress"),
                           "ImageRequest")
            cam = _typed("simGetImages", n, r["camera_name"], str, "camera_name")
            kind = _typed("simGetImages", n, r["image_type"], int, "image_type")
            as_float = _typed("simGetImages", n, r["pixels_as_float"], bool, "pixels_as_float")
            compress = _typed("simGetImages", n, r["compress"], bool, "compress")
            self._camera(cam, "simGetImages", n)
            if cam not in renders:  # one render per camera and call, like one frame
                renders[cam] = self.render(cam)
            rgb, depth, seg = renders[cam]
            pos, q = self._cam_pose(cam)
            api_pose = self._pose_out(pos, q)
            resp = {"image_data_uint8": b"", "image_data_float": [], "camera_position": api_pose["position"],
                    "camera_orientation": api_pose["orientation"], "time_stamp": time.time_ns(), "message": "",
                    "pixels_as_float": as_float, "compress": compress, "width": self.width, "height": self.height,
                    "image_type": kind}
            if self.api == "current":
                resp["camera_name"] = cam
            if as_float:
                if kind not in (1, 2):
                    raise BadCall(f"rpclib: function 'simGetImages' threw an exception. The exception is: "
                                  f"image type {kind} has no float pixels in this double")
                resp["image_data_float"] = depth.ravel().tolist()
                resp["image_data_uint8"] = b"\x00"  # rpclib cannot send an empty vector
            else:
                img = {0: rgb, 5: seg}.get(kind)
                if img is None:
                    raise BadCall(f"rpclib: function 'simGetImages' threw an exception. The exception is: "
                                  f"image type {kind} needs pixels_as_float in this double")
                bgr = np.ascontiguousarray(img[:, :, ::-1])
                resp["image_data_uint8"] = cv2.imencode(".png", bgr)[1].tobytes() if compress else bgr.tobytes()
                resp["image_data_float"] = [0.0]
            out.append(resp)
        return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=41451)
    ap.add_argument("--api", choices=("current", "legacy"), default="current")
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--height", type=int, default=48)
    ap.add_argument("--palette", type=Path, help="also write the segmentation palette (seg_rgbs.txt layout) here")
    args = ap.parse_args()
    if args.palette:
        write_palette(args.palette)
    srv = FakeAirSim(args.port, args.api, args.width, args.height).start()
    print(f"fake AirSim listening on 127.0.0.1:{srv.port} ({args.api} API); Ctrl-C stops it", flush=True)
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        srv.stop()


if __name__ == "__main__":
    main()


# ---------------------------------------------------------------------- task files for the tests
# the UAV starts at NED (0, -20, -5) facing north; the target car sits 30 m ahead
TASK_WORLD = [
    Box("Building_A", (10.0, -45.0, -15.0), (20.0, -30.0, 0.0), (200, 180, 150)),
    Box("TargetCar_1", (30.0, -22.0, -2.0), (34.0, -18.0, 0.0), (200, 30, 30)),
    Box("Tree_7", (-20.0, -12.0, -6.0), (-18.0, -10.0, 0.0), (40, 140, 40)),
]


def task_world() -> World:
    return World(boxes=list(TASK_WORLD))


def write_published_tasks(directory: Path, with_scene_5: bool = False) -> Path:
    """A task file in the published CityAVOS schema (AirSim NED positions) with a scenes.json whose
    record is in the published records' flipped frame (y and z negated), like records 1-3."""
    import json

    directory.mkdir(parents=True, exist_ok=True)
    (directory / "scenes.json").write_text(json.dumps([{
        "x_min": -40, "x_max": 60, "y_min": 10, "y_max": 40, "z_min": 1, "z_max": 30, "x_interval": 5,
        "z_interval": 5, "x_interval_s": 1, "z_interval_s": 1, "step_x": 10, "step_z": 5, "step_all": 8}]))
    img = directory / "target_image" / "Scene1" / "RedCar.png"
    img.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(img), np.full((8, 8, 3), 30, np.uint8))
    base = {"scene_id": "1", "mission_grade": "1", "target_pos": [32.0, -20.0, -1.0], "target_text": "a red car",
            "target_image_path": "data/target_image/Scene1/RedCar.png"}
    yaws = [0, 90, 1.5707963267948966]  # the last one is a radian copy, as in the published 2420 file
    tasks = [dict(base, mission_id=str(i + 1), initial_pos=[0.0, -20.0, -5.0, 0, 0, y]) for i, y in enumerate(yaws)]
    if with_scene_5:
        tasks.append(dict(base, mission_id="4", scene_id="5", initial_pos=[0.0, -20.0, -5.0, 0, 0, 0]))
    path = directory / "tasks.json"
    path.write_text(json.dumps(tasks))
    (directory / "objects.json").write_text(json.dumps({"RedCar": "TargetCar_1"}))
    return path
