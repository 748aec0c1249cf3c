"""The `airsim` simulator: EmbodiedCity (or any AirSim / Colosseum build) over msgpack-rpc.

The UAV is teleported with simSetVehiclePose, as the released CityAVOS code does; images come
from simGetImages; the success oracle reads a segmentation image in which only the target's
meshes carry a non-zero id, or, when the target's mesh is not known, projects the target point
into the last depth image. Agents get RGB, depth, pose and intrinsics only: the segmentation
image, the target's mesh name and simGetObjectPose are the runner's (oracle, prepare_task).
"""
from __future__ import annotations

import dataclasses
import json
import logging
import math
import threading
import time
import weakref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from avos_core.config import POSITIVE, TIMEOUT, InvalidConfig, check_ranges, one_of, result_neutral
from avos_core.errors import AvosError
from avos_core.frames import (enu_to_ned, enu_yaw_to_ned, flip_yz, flip_yz_quaternion, ned_quaternion, ned_to_enu,
                              ned_yaw_pitch, ned_yaw_to_enu)
from avos_core.interfaces import Simulator
from avos_core.tasks import scene_record_problem
from avos_nav.motion import apply_action
from avos_core.types import Action, Intrinsics, Observation, Pose, SceneInfo, StepOutcome, Task, normalize_yaw

from avos_plugins.airsim import protocol as P
from avos_plugins.airsim.rpc import MsgpackRpcClient, RpcConnectionError, RpcError, RpcTimeout

log = logging.getLogger("avos.airsim")

SCENE_FRAMES = ("auto", "enu", "airsim_ned", "airsim_ned_flipped")
YAW_UNITS = ("auto", "degrees", "radians")
COLLISIONS = ("ignore", "refuse")
VISIBILITY = ("auto", "segmentation", "depth")
APIS = ("auto", "current", "legacy")
BOX_KEYS = ("x_min", "x_max", "y_min", "y_max", "z_min", "z_max")
MAX_BACKOFF_S = 8.0
# AirSim has one vehicle per name: two episodes of this process must not fly it at once
_DRIVERS: dict[tuple[str, int, str], "weakref.ref[AirSimSimulator]"] = {}
_DRIVERS_LOCK = threading.Lock()


class AirSimError(AvosError):
    """A one-line error about the AirSim connection, its answers or the adapter's options."""


@dataclass
class AirSimConfig:
    """Options of the AirSim / EmbodiedCity adapter (docs/airsim.md)."""

    host: str = result_neutral("127.0.0.1")  # machine running EmbodiedCity / AirSim
    port: int = result_neutral(41451)  # AirSim's RPC port (settings.json ApiServerPort)
    vehicle_name: str = ""  # vehicle of settings.json Vehicles; "" = the default vehicle
    camera: str = "0"  # camera of the RGB (Scene) image; "0" = front centre
    depth_camera: str = ""  # camera of the DepthPlanar image; "" = `camera`
    segmentation_camera: str = ""  # camera of the Segmentation image (success oracle); "" = `camera`
    external_camera: bool = False  # the cameras are settings.json ExternalCameras
    api: str = one_of("auto", APIS)  # auto / current (camera calls carry `external`: AirSim 1.8, Colosseum) / legacy
    rgb_compress: bool = True  # ask for PNG-compressed Scene images (false: raw pixels)
    raw_bgr: bool = True  # raw (uncompressed) Scene images arrive as BGR
    max_depth: float = 100.0  # depth is clipped here (metres), as in the released code
    flip_yz: bool = False  # UE5 inversion: the build's API frame has y and z negated relative to the task files
    scene_frame: str = one_of("auto", SCENE_FRAMES)  # frame of the tasks' scene records: auto / enu / airsim_ned / airsim_ned_flipped
    scenes: dict[str, Any] = field(default_factory=dict)  # scene id -> record (x_min..z_max, step_x, step_z, frame, ...)
    yaw_units: str = one_of("auto", YAW_UNITS)  # start yaws: auto (the loader's radian_yaw finding) / degrees / radians
    yaw_units_by_file: dict[str, str] = field(default_factory=dict)  # task file name or stem -> yaw units, over `yaw_units`
    collisions: str = one_of("ignore", COLLISIONS)  # ignore: teleport through obstacles (released code) / refuse the colliding move
    collision_wait_s: float = 1.0  # refuse: how long to wait for the teleport to land or collide
    pause_physics: bool = False  # simPause(true) once connected, so physics does not move the UAV
    settle_s: float = 0.05  # wait after each teleport before the images are taken
    visibility: str = one_of("auto", VISIBILITY)  # success oracle: auto (segmentation when the mesh is known) / segmentation / depth
    target_objects: dict[str, str] = field(default_factory=dict)  # task id or target image stem -> mesh name regex
    target_objects_file: str = ""  # a JSON object in the layout of `target_objects`
    target_segmentation_id: int = 255  # segmentation id given to the target's meshes (every other mesh gets 0)
    segmentation_palette: str = ""  # AirSim's seg_rgbs.txt; "" = every colour but id 0's is the target
    background_rgb: list[int] = field(default_factory=lambda: [0, 0, 0])  # colour of id 0 when there is no palette
    reset_segmentation_ids: bool = True  # set every mesh to id 0 once per connection
    min_target_pixels: int = 20  # segmentation oracle: visible with at least this many target pixels
    occlusion_tolerance: float = 2.0  # depth oracle: metres the view may end before the target point
    timeout_s: float = result_neutral(10.0)  # deadline of one RPC call
    connect_timeout_s: float = result_neutral(3.0)  # deadline of opening the connection
    segmentation_timeout_s: float = result_neutral(120.0)  # deadline of the id reset over every mesh (slow in a city)
    reconnect_attempts: int = result_neutral(3)  # reconnects after a lost connection or a timeout, then an error
    reconnect_backoff_s: float = result_neutral(1.0)  # wait before the first reconnect; doubles, at most 8 s
    check_connection: bool = result_neutral(True)  # before the run: one ping, fail on one line when unreachable

    def validate(self) -> None:
        for fname, units in self.yaw_units_by_file.items():
            if units not in YAW_UNITS:
                raise InvalidConfig(f"yaw_units_by_file.{fname}", units, YAW_UNITS)
        check_ranges(self, {
            "port": (1, 65535, "1..65535 (a TCP port)"), "max_depth": (POSITIVE, None, "> 0 (metres)"),
            "collision_wait_s": (0, None, ">= 0 (seconds)"), "settle_s": (0, None, ">= 0 (seconds; 0: no wait)"),
            "target_segmentation_id": (1, 255, "1..255"), "min_target_pixels": (1, None, ">= 1"),
            "occlusion_tolerance": (0, None, ">= 0 (metres)"), "timeout_s": TIMEOUT,
            "connect_timeout_s": TIMEOUT, "segmentation_timeout_s": TIMEOUT,
            "reconnect_attempts": (0, None, ">= 0"), "reconnect_backoff_s": (0, None, ">= 0 (seconds)")})
        if len(self.background_rgb) != 3 or not all(0 <= v <= 255 for v in self.background_rgb):
            raise InvalidConfig("background_rgb", self.background_rgb, "three numbers [R, G, B], each 0..255")
        for sid, rec in self.scenes.items():
            _scene_from_record(str(sid), rec)


def _to_enu_box(lo: np.ndarray, hi: np.ndarray, frame: str) -> tuple[np.ndarray, np.ndarray]:
    """A record's bounds (given in `frame`) as an ENU box."""
    if frame == "enu":
        return lo, hi
    corners = np.array([lo, hi], float)
    if frame == "airsim_ned_flipped":  # records 1-3 of the published scenes.json: NED with y and z negated
        corners = corners * np.array([1.0, -1.0, -1.0])
    enu = corners[:, [1, 0, 2]] * np.array([1.0, 1.0, -1.0])
    return enu.min(axis=0), enu.max(axis=0)


def _scene_in(scene: SceneInfo, frame: str) -> SceneInfo:
    lo, hi = _to_enu_box(scene.bounds_min, scene.bounds_max, frame)
    return dataclasses.replace(scene, x_min=float(lo[0]), x_max=float(hi[0]), y_min=float(lo[1]), y_max=float(hi[1]),
                               z_min=float(lo[2]), z_max=float(hi[2]))


def _scene_from_record(sid: str, rec: Any) -> tuple[SceneInfo, str]:
    """The `scenes.<sid>` record of the config as a SceneInfo and its frame; a bad record raises
    InvalidConfig (`AirSimConfig.validate` reads every record before the run)."""
    where = f"scenes.{sid}"
    mapping = f"a mapping with {', '.join(BOX_KEYS)}, step_x, step_z"
    if not isinstance(rec, dict):
        raise InvalidConfig(where, rec, mapping)
    missing = [k for k in (*BOX_KEYS, "step_x", "step_z") if k not in rec]
    if missing:
        raise InvalidConfig(where, ..., mapping, f"lacks {', '.join(missing)}")
    known = {*BOX_KEYS, "step_x", "step_z", "step_all", "x_interval", "z_interval", "x_interval_s", "z_interval_s",
             "frame", "scene_id"}
    unknown = sorted(set(rec) - known)
    if unknown:
        raise InvalidConfig(where, ..., f"keys {', '.join(sorted(known))}", f"unknown key(s) {', '.join(unknown)}")
    problem = scene_record_problem(rec)
    if problem:
        raise InvalidConfig(where, ..., f"{mapping}, finite numbers, steps > 0", problem)
    frame = str(rec.get("frame", "enu"))
    if frame not in SCENE_FRAMES[1:]:
        raise InvalidConfig(f"{where}.frame", frame, SCENE_FRAMES[1:])
    try:
        scene = SceneInfo(sid, *(float(rec[k]) for k in BOX_KEYS), step_x=float(rec["step_x"]), step_z=float(rec["step_z"]),
                          step_limit=int(rec.get("step_all", 40)), x_interval=float(rec.get("x_interval", 5)),
                          z_interval=float(rec.get("z_interval", 5)), x_interval_s=float(rec.get("x_interval_s", 1)),
                          z_interval_s=float(rec.get("z_interval_s", 1)))
    except (TypeError, ValueError) as exc:
        raise InvalidConfig(where, ..., f"{mapping}, all numbers", str(exc)) from None
    return scene, frame


def _looks_radian(raw: float) -> bool:
    """The task-file audit's ``radian_yaw`` rule: a yaw that is not a whole degree and lies within 2 pi."""
    return not float(raw).is_integer() and abs(raw) <= 2 * math.pi + 1e-3


class AirSimSimulator(Simulator):
    """Runs CityAVOS tasks in EmbodiedCity (UE 5.3 + Colosseum) or any AirSim build, over the network."""

    name = "airsim"
    Config = AirSimConfig
    # AirSim's segmentation image marks only the target (the oracle's channel): as ground truth it
    # would give the answer away, so a privileged segmenter (`gt`) is refused here
    ground_truth = False

    def __init__(self, cfg: AirSimConfig):
        super().__init__(cfg)  # runs AirSimConfig.validate: the records below parse
        self.scene_overrides = {str(k): _scene_from_record(str(k), v) for k, v in cfg.scenes.items()}
        self.objects = dict(self._load_objects_file(cfg.target_objects_file)) if cfg.target_objects_file else {}
        self.objects.update({str(k): str(v) for k, v in cfg.target_objects.items()})
        palette = P.load_palette(cfg.segmentation_palette) if cfg.segmentation_palette else None
        if palette is not None and cfg.target_segmentation_id not in palette:
            raise AirSimError(f"simulator.segmentation_palette has no colour for id {cfg.target_segmentation_id}")
        self.target_color = palette[cfg.target_segmentation_id] if palette else None
        self.client = MsgpackRpcClient(cfg.host, cfg.port, cfg.timeout_s, cfg.connect_timeout_s)
        self.api = cfg.api
        self._ready = False  # session set up on the current connection
        self._fov: dict[str, float] = {}
        self._seg_reset = False
        self._seg_target: Optional[str] = None
        self._reachable: Optional[str] = None  # check_task's connection verdict ("" = fine)
        self.task: Optional[Task] = None
        self.vehicle: Optional[Pose] = None  # commanded UAV pose, ENU (pitch: the vehicle's, not the camera's)
        self.last_obs: Optional[Observation] = None
        self.reconnects = 0
        self.sessions = 0  # connections set up so far

    # ---------------------------------------------------------------- task resolution (no RPC)

    @staticmethod
    def _load_objects_file(path: str) -> dict[str, str]:
        p = Path(path)
        if not p.is_file():
            raise AirSimError(f"simulator.target_objects_file not found: {p}")
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise AirSimError(f"simulator.target_objects_file {p}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
        if not isinstance(data, dict) or not all(isinstance(v, str) for v in data.values()):
            raise AirSimError(f"simulator.target_objects_file {p}: expected a JSON object of task id / image stem -> mesh name")
        return {str(k): v for k, v in data.items()}

    def target_object(self, task: Task) -> Optional[str]:
        """The mesh name (regex) of the task's target, when configured or carried by the task."""
        for key in (task.id, Path(task.target_image_path).stem):
            if key in self.objects:
                return self.objects[key]
        tid = task.extras.get("target_id")
        return tid if isinstance(tid, str) and tid else None

    def visibility_mode(self, task: Task) -> str:
        if self.cfg.visibility == "auto":
            return "segmentation" if self.target_object(task) else "depth"
        return self.cfg.visibility

    def resolve_scene(self, task: Task) -> tuple[Optional[SceneInfo], str]:
        """The task's scene record in the world frame, or None and why not."""
        sid = task.scene.scene_id
        if sid in self.scene_overrides:
            scene, frame = self.scene_overrides[sid]
            candidates = [(_scene_in(scene, frame), frame)]
        else:
            if not np.all(np.isfinite(task.scene.bounds_min)) or not np.all(np.isfinite(task.scene.bounds_max)):
                return None, (f"scene {sid} has no scene record (no bounds or step sizes); give one with "
                              f"+simulator.scenes.{sid}={{x_min:..,x_max:..,y_min:..,y_max:..,z_min:..,z_max:..,step_x:..,"
                              f"step_z:..,frame:airsim_ned}} or leave the scene out with dataset.scene (docs/airsim.md)")
            frames = SCENE_FRAMES[1:] if self.cfg.scene_frame == "auto" else (self.cfg.scene_frame,)
            candidates = [(_scene_in(task.scene, f), f) for f in frames]
        for scene, _ in candidates:
            if scene.contains(task.start_pose):
                return scene, ""
        s = task.start_pose
        tried = ", ".join(f for _, f in candidates)
        return None, (f"start position ({s.x:.2f}, {s.y:.2f}, {s.z:.2f}) (ENU) lies outside scene {sid}'s record read as "
                      f"{tried}; fix the record or simulator.scene_frame")

    def yaw_units_for(self, task: Task) -> str:
        """`yaw_units_by_file` by the task file's name, its stem (no dot: easy on the command line) or path."""
        by = self.cfg.yaw_units_by_file
        if task.source:
            src = Path(task.source)
            for key in (src.name, src.stem, task.source):
                if key in by:
                    return by[key]
        return self.cfg.yaw_units

    def resolve_start(self, task: Task) -> Pose:
        """The start pose with the start yaw read in the units the task file uses."""
        raw = task.extras.get("raw_yaw")
        units = self.yaw_units_for(task)
        if raw is None or units == "degrees":
            return task.start_pose
        if units == "auto":
            if not _looks_radian(float(raw)):
                return task.start_pose
        ned = task.extras.get("frame", "airsim_ned") == "airsim_ned"
        as_degrees = ned_yaw_to_enu(float(raw)) if ned else normalize_yaw(float(raw))
        if abs(normalize_yaw(task.start_pose.yaw - as_degrees)) > 1e-6:
            return task.start_pose  # the dataset already read this yaw some other way: leave it
        deg = math.degrees(float(raw))
        return task.start_pose.moved(yaw=ned_yaw_to_enu(deg) if ned else normalize_yaw(deg))

    def check_task(self, task: Task) -> Optional[str]:
        scene, why = self.resolve_scene(task)
        if scene is None:
            return why
        mode = self.visibility_mode(task)
        name = self.target_object(task)
        if mode == "segmentation" and not name:
            return (f"simulator.visibility=segmentation needs the target's mesh name: add task {task.id} or image stem "
                    f"{Path(task.target_image_path).stem!r} to simulator.target_objects")
        if not np.all(np.isfinite(task.target_position)) and not name:
            return "the task gives no target position and no target mesh is configured to ask simGetObjectPose for one"
        if self.cfg.check_connection:
            if self._reachable is None:
                self._reachable = self._probe()
            if self._reachable:
                return self._reachable
        return None

    def _probe(self) -> str:
        try:
            self.client.connect()
            self.client.call("ping")
            return ""
        except RpcError as exc:
            return (f"cannot reach AirSim at {self.client.address}: {exc}; start EmbodiedCity there, or fix "
                    f"simulator.host / simulator.port (settings.json ApiServerPort) and the firewall")
        finally:
            self.client.close()

    def prepare_task(self, task: Task) -> Task:
        scene, why = self.resolve_scene(task)
        if scene is None:
            raise AirSimError(f"task {task.id}: {why}")
        start = self.resolve_start(task)
        target = task.target_position
        if not np.all(np.isfinite(target)):
            target = self._object_position(task)
        if scene == task.scene and start == task.start_pose and target == task.target_position:
            return task
        return dataclasses.replace(task, scene=scene, start_pose=start, target_position=tuple(map(float, target)))

    # ---------------------------------------------------------------- frames

    def _to_api(self, pose: Pose) -> dict[str, Any]:
        pos = enu_to_ned(pose.x, pose.y, pose.z)
        q = ned_quaternion(enu_yaw_to_ned(pose.yaw), pose.pitch)
        if self.cfg.flip_yz:
            pos, q = flip_yz(*pos), flip_yz_quaternion(*q)
        return P.pose(pos, q)

    def _from_api_position(self, pos: tuple[float, float, float]) -> tuple[float, float, float]:
        return ned_to_enu(*(flip_yz(*pos) if self.cfg.flip_yz else pos))

    def _from_api_orientation(self, q: tuple[float, float, float, float]) -> tuple[float, float]:
        """ENU yaw and pitch (degrees) of an API orientation."""
        yaw, pitch = ned_yaw_pitch(*(flip_yz_quaternion(*q) if self.cfg.flip_yz else q))
        return ned_yaw_to_enu(yaw), pitch

    # ---------------------------------------------------------------- connection

    def _ensure_session(self) -> None:
        """Connect and set the simulator up; after a reconnect, put the episode's state back."""
        if self.client.connected and self._ready:
            return
        self._claim_vehicle()
        self._ready = False
        self._fov.clear()
        self._seg_reset = False
        self.client.connect()
        self.client.call("ping")
        if self.cfg.pause_physics:
            self.client.call("simPause", True)
        self._ready = True
        self.sessions += 1
        if self.sessions > 1 and self.task is not None and self.vehicle is not None:
            # a reconnect: the simulator may have restarted and forgotten the episode
            log.warning("airsim: reconnected to %s; restoring the episode (UAV pose%s)", self.client.address,
                        ", target segmentation id" if self._seg_target else "")
            self._setup_segmentation(self.task, direct=True)
            self.client.call("simSetVehiclePose", self._to_api(self.vehicle), True, self.cfg.vehicle_name)

    def _claim_vehicle(self) -> None:
        key = (self.cfg.host, int(self.cfg.port), self.cfg.vehicle_name)
        with _DRIVERS_LOCK:
            ref = _DRIVERS.get(key)
            other = ref() if ref is not None else None
            if other is not None and other is not self and other.client.connected:
                raise AirSimError(f"airsim: another episode of this run already flies vehicle {self.cfg.vehicle_name!r} at "
                                  f"{self.client.address}; AirSim has one vehicle per name: use runner.concurrency=1 "
                                  f"and runner.workers=1")
            _DRIVERS[key] = weakref.ref(self)

    def _call(self, method: str, *args: Any, timeout: Optional[float] = None) -> Any:
        """One RPC with bounded reconnects (exponential backoff) on a lost connection or a timeout."""
        attempts = self.cfg.reconnect_attempts
        started, last = time.monotonic(), None
        for attempt in range(attempts + 1):
            try:
                self._ensure_session()
                return self.client.call(method, *args, timeout=timeout)
            except (RpcConnectionError, RpcTimeout) as exc:
                last = exc
                self.client.close()
                self._ready = False
                if attempt == attempts:
                    break
                wait = min(self.cfg.reconnect_backoff_s * 2 ** attempt, MAX_BACKOFF_S)
                log.warning("airsim: %s; reconnecting in %.1f s (attempt %d of %d)", exc, wait, attempt + 1, attempts)
                time.sleep(wait)
                self.reconnects += 1
            except RpcError as exc:  # a server error or not msgpack-rpc at all: a retry would not help
                raise AirSimError(f"airsim at {self.client.address}: {exc}") from None
        raise AirSimError(f"airsim at {self.client.address}: {last}; gave up after {attempts} reconnect attempt(s) over "
                          f"{time.monotonic() - started:.1f} s (is the simulator still running?)")

    def _camera_call(self, method: str, *args: Any) -> Any:
        """A call whose newer signature ends with the `external` flag; `api=auto` learns which one the server has."""
        if self.api in ("auto", "current"):
            try:
                out = self._call(method, *args, self.cfg.external_camera)
                if self.api == "auto":
                    self.api = "current"
                return out
            except AirSimError as exc:
                if self.api != "auto" or "number of arguments" not in str(exc):
                    raise
                self.api = "legacy"
                log.info("airsim: the server has the pre-1.8 camera API (no `external` argument)")
        if self.cfg.external_camera:
            raise AirSimError("simulator.external_camera=true needs an AirSim build whose camera calls take `external` "
                              "(AirSim 1.8 or Colosseum); this server has the older API")
        return self._call(method, *args)

    # ---------------------------------------------------------------- episode

    def _setup_segmentation(self, task: Task, direct: bool = False) -> None:
        call: Callable[..., Any] = self.client.call if direct else self._call
        name = self.target_object(task) if self.visibility_mode(task) == "segmentation" else None
        if name is None:
            return
        if self.cfg.reset_segmentation_ids and not self._seg_reset:
            call("simSetSegmentationObjectID", ".*", 0, True, timeout=self.cfg.segmentation_timeout_s)
            self._seg_reset = True
            self._seg_target = None
        if self._seg_target and self._seg_target != name:
            call("simSetSegmentationObjectID", self._seg_target, 0, True)
        found = call("simSetSegmentationObjectID", name, self.cfg.target_segmentation_id, True)
        if found is False:
            raise AirSimError(f"task {task.id}: no mesh matches the target object {name!r} (simSetSegmentationObjectID "
                              f"returned false); check simulator.target_objects")
        self._seg_target = name

    def _object_position(self, task: Task) -> tuple[float, float, float]:
        name = self.target_object(task)
        if not name:
            raise AirSimError(f"task {task.id}: no target position and no target mesh to ask simGetObjectPose for")
        pos, _ = P.decode_pose(self._call("simGetObjectPose", name), f"simGetObjectPose({name!r})")
        if not np.all(np.isfinite(pos)):
            raise AirSimError(f"task {task.id}: simGetObjectPose({name!r}) found no such object (NaN pose)")
        return self._from_api_position(pos)

    def _teleport(self, pose: Pose, ignore_collision: bool = True) -> None:
        self._call("simSetVehiclePose", self._to_api(pose), ignore_collision, self.cfg.vehicle_name)
        if self.cfg.settle_s > 0:
            time.sleep(self.cfg.settle_s)

    def _intrinsics(self, camera: str, width: int, height: int) -> Intrinsics:
        if camera not in self._fov:
            info = self._camera_call("simGetCameraInfo", camera, self.cfg.vehicle_name)
            self._fov[camera] = P.decode_camera_fov(info, camera)
        f = (width / 2.0) / math.tan(math.radians(self._fov[camera]) / 2.0)
        return Intrinsics(width, height, f, f, width / 2.0, height / 2.0)

    def _cameras(self) -> tuple[str, str, str]:
        c = self.cfg.camera
        return c, self.cfg.depth_camera or c, self.cfg.segmentation_camera or c

    def _observe(self) -> Observation:
        assert self.vehicle is not None
        rgb_cam, depth_cam, _ = self._cameras()
        reqs = [P.image_request(rgb_cam, P.SCENE, False, self.cfg.rgb_compress),
                P.image_request(depth_cam, P.DEPTH_PLANAR, True, False)]
        resps = self._camera_call("simGetImages", reqs, self.cfg.vehicle_name)
        if not isinstance(resps, list) or len(resps) != len(reqs):
            raise AirSimError(f"airsim: simGetImages answered {P._short(resps)} for {len(reqs)} requests")
        rgb = P.decode_color(resps[0], f"Scene (camera {rgb_cam!r})", self.cfg.raw_bgr)
        depth = P.decode_float(resps[1], f"DepthPlanar (camera {depth_cam!r})")
        if rgb.shape[:2] != depth.shape:
            raise AirSimError(f"airsim: Scene image is {rgb.shape[1]}x{rgb.shape[0]} but DepthPlanar is "
                              f"{depth.shape[1]}x{depth.shape[0]}; give both cameras the same CaptureSettings size")
        depth = np.where(np.isfinite(depth), np.minimum(depth, self.cfg.max_depth), self.cfg.max_depth).astype(np.float32)
        intr = self._intrinsics(depth_cam, depth.shape[1], depth.shape[0])
        pitch = self.vehicle.pitch
        orientation = resps[1].get("camera_orientation")
        if isinstance(orientation, dict):
            cam_yaw, pitch = self._from_api_orientation(P.decode_quaternionr(orientation, "camera_orientation"))
            if abs(normalize_yaw(cam_yaw - self.vehicle.yaw)) > 2.0 and abs(pitch) < 85.0:
                raise AirSimError(f"airsim: camera {depth_cam!r} faces {normalize_yaw(cam_yaw - self.vehicle.yaw):.0f} degrees "
                                  f"off the UAV's heading; avos needs a forward-facing camera (Yaw 0 in settings.json)")
        pose = Pose(self.vehicle.x, self.vehicle.y, self.vehicle.z, self.vehicle.yaw, pitch)
        # RGB, depth, pose and intrinsics only: the segmentation image (where only the target's meshes
        # carry an id) and simGetObjectPose serve the runner's oracle and prepare_task, never an agent
        self.last_obs = Observation(rgb, depth, pose, intr, max_depth=self.cfg.max_depth)
        return self.last_obs

    def reset(self, task: Task) -> Observation:
        task = self.prepare_task(task)
        # set before the first call, so that a reconnect in between restores this episode
        self.task, self.vehicle, self.last_obs = task, task.start_pose, None
        self._setup_segmentation(task)
        self._teleport(task.start_pose)
        return self._observe()

    def step(self, action: Action) -> StepOutcome:
        if self.task is None or self.vehicle is None or self.last_obs is None:
            raise AirSimError("airsim: step() before reset()")
        scene = self.task.scene
        new = apply_action(self.vehicle, action, scene.step_x, scene.step_z)
        if action is Action.STOP:
            return StepOutcome(self.last_obs, False)
        if not scene.contains(new):
            return StepOutcome(self.last_obs, False, "out_of_bounds")
        if self.cfg.collisions == "refuse" and self._collides(new):
            self._teleport(self.vehicle)
            return StepOutcome(self.last_obs, False, "collision")
        if self.cfg.collisions == "ignore":
            self._teleport(new)
        self.vehicle = new
        return StepOutcome(self._observe(), True)

    def _collides(self, new: Pose) -> bool:
        """Move with collisions honoured; True when AirSim reports a new collision or the UAV stops short."""
        before = self._call("simGetCollisionInfo", self.cfg.vehicle_name)
        stamp = before.get("time_stamp") if isinstance(before, dict) else None
        self._call("simSetVehiclePose", self._to_api(new), False, self.cfg.vehicle_name)
        goal = new.position
        deadline = time.monotonic() + self.cfg.collision_wait_s
        while True:
            info = self._call("simGetCollisionInfo", self.cfg.vehicle_name)
            if isinstance(info, dict) and info.get("has_collided") and info.get("time_stamp") != stamp:
                return True
            pos, _ = P.decode_pose(self._call("simGetVehiclePose", self.cfg.vehicle_name), "simGetVehiclePose")
            if float(np.linalg.norm(np.asarray(self._from_api_position(pos)) - goal)) < 0.5:
                if self.cfg.settle_s > 0:
                    time.sleep(self.cfg.settle_s)
                return False
            if time.monotonic() >= deadline:
                return True  # the teleport never arrived: swept into something
            time.sleep(0.02)

    def target_visible(self) -> bool:
        if self.task is None or self.last_obs is None:
            return False
        if self.visibility_mode(self.task) == "segmentation":
            return self._visible_by_segmentation()
        return self._visible_by_depth(self.last_obs, np.asarray(self.task.target_position, float))

    def _visible_by_segmentation(self) -> bool:
        # PNG is lossless and fixes the channel order, which raw segmentation pixels leave open
        _, _, cam = self._cameras()
        resps = self._camera_call("simGetImages", [P.image_request(cam, P.SEGMENTATION, False, True)], self.cfg.vehicle_name)
        if not isinstance(resps, list) or len(resps) != 1:
            raise AirSimError(f"airsim: simGetImages answered {P._short(resps)} for 1 request")
        seg = P.decode_color(resps[0], f"Segmentation (camera {cam!r})", self.cfg.raw_bgr)
        mask = P.target_mask(seg, self.target_color, tuple(int(c) for c in self.cfg.background_rgb))
        return int(mask.sum()) >= self.cfg.min_target_pixels

    def _visible_by_depth(self, obs: Observation, target: np.ndarray) -> bool:
        """The target point projects into the image and the depth there does not end before it."""
        cam = obs.pose.rotation().T @ (target - obs.pose.position)
        z = float(cam[2])
        if z <= 0.1 or z >= obs.max_depth:
            return False
        intr = obs.intrinsics
        u, v = intr.fx * cam[0] / z + intr.cx, intr.fy * cam[1] / z + intr.cy
        if not (0 <= u < intr.width and 0 <= v < intr.height):
            return False
        r = 2  # a small window: the task's target point sits on the object's surface
        iu, iv = int(u), int(v)
        window = obs.depth[max(iv - r, 0):iv + r + 1, max(iu - r, 0):iu + r + 1]
        return bool(float(window.max()) >= z - self.cfg.occlusion_tolerance)

    def close(self) -> None:
        self.client.close()
        self._ready = False
        with _DRIVERS_LOCK:
            key = (self.cfg.host, int(self.cfg.port), self.cfg.vehicle_name)
            ref = _DRIVERS.get(key)
            if ref is not None and ref() is self:
                del _DRIVERS[key]
