"""AirSim's RPC data types as msgpack maps, and decoding of its image responses.

Field names follow AirSim's ``RpcLibAdaptorsBase.hpp`` (MSGPACK_DEFINE_MAP): structs travel as
maps keyed by field name, so key order does not matter but names and types do.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np

from avos_core.errors import AvosError

# ImageType enum values
SCENE, DEPTH_PLANAR, DEPTH_PERSPECTIVE, SEGMENTATION = 0, 1, 2, 5


def vector3r(x: float, y: float, z: float) -> dict[str, float]:
    return {"x_val": float(x), "y_val": float(y), "z_val": float(z)}


def quaternionr(w: float, x: float, y: float, z: float) -> dict[str, float]:
    return {"w_val": float(w), "x_val": float(x), "y_val": float(y), "z_val": float(z)}


def pose(position: tuple[float, float, float], orientation: tuple[float, float, float, float]) -> dict[str, Any]:
    """A Pose map; orientation is (w, x, y, z)."""
    return {"position": vector3r(*position), "orientation": quaternionr(*orientation)}


def image_request(camera_name: str, image_type: int, pixels_as_float: bool, compress: bool) -> dict[str, Any]:
    return {"camera_name": str(camera_name), "image_type": int(image_type), "pixels_as_float": bool(pixels_as_float),
            "compress": bool(compress)}


def _num(d: Any, key: str, what: str) -> float:
    if not isinstance(d, dict) or key not in d:
        raise AvosError(f"airsim: malformed {what}: expected a map with {key!r}, got {_short(d)}")
    v = d[key]
    if not isinstance(v, (int, float)):
        raise AvosError(f"airsim: malformed {what}: {key!r} is {_short(v)}, not a number")
    return float(v)


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def decode_vector3r(d: Any, what: str = "Vector3r") -> tuple[float, float, float]:
    return (_num(d, "x_val", what), _num(d, "y_val", what), _num(d, "z_val", what))


def decode_quaternionr(d: Any, what: str = "Quaternionr") -> tuple[float, float, float, float]:
    return (_num(d, "w_val", what), _num(d, "x_val", what), _num(d, "y_val", what), _num(d, "z_val", what))


def decode_pose(d: Any, what: str = "Pose") -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    if not isinstance(d, dict) or "position" not in d or "orientation" not in d:
        raise AvosError(f"airsim: malformed {what}: expected a map with position and orientation, got {_short(d)}")
    return decode_vector3r(d["position"], f"{what}.position"), decode_quaternionr(d["orientation"], f"{what}.orientation")


def decode_camera_fov(d: Any, camera: str) -> float:
    """CameraInfo {pose, fov, proj_mat}: the horizontal field of view in degrees."""
    fov = _num(d, "fov", f"CameraInfo of camera {camera!r}")
    if not 1.0 <= fov < 179.0:
        raise AvosError(f"airsim: camera {camera!r} reports fov {fov:g} degrees; check its FOV_Degrees in settings.json")
    return fov


def _as_bytes(data: Any) -> bytes:
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data)
    if isinstance(data, str):  # a server that packs std::vector<uint8_t> as a raw string
        return data.encode("utf-8", "surrogateescape")
    if isinstance(data, (list, tuple)):
        return np.asarray(data, dtype=np.uint8).tobytes()
    raise AvosError(f"airsim: image_data_uint8 is {type(data).__name__}, expected bytes")


def _checked(resp: Any, what: str) -> tuple[int, int]:
    if not isinstance(resp, dict):
        raise AvosError(f"airsim: malformed ImageResponse for {what}: {_short(resp)}")
    w, h = int(resp.get("width") or 0), int(resp.get("height") or 0)
    if w <= 0 or h <= 0:
        msg = resp.get("message") or ""
        raise AvosError(f"airsim: empty {what} image (width {w}, height {h}{'; ' + str(msg) if msg else ''}); "
                        f"check the camera name and CaptureSettings in settings.json")
    return w, h


def decode_color(resp: Any, what: str, raw_bgr: bool = True) -> np.ndarray:
    """RGB uint8 HxWx3 from a Scene/Segmentation response, PNG-compressed or raw (3 or 4 channels)."""
    w, h = _checked(resp, what)
    data = _as_bytes(resp.get("image_data_uint8", b""))
    if resp.get("compress"):
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise AvosError(f"airsim: {what} image claims compress=true but is not a decodable PNG ({len(data)} bytes)")
        if img.ndim == 2:
            img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
        bgr = img[:, :, :3]
        if bgr.shape[:2] != (h, w):
            raise AvosError(f"airsim: {what} PNG is {bgr.shape[1]}x{bgr.shape[0]}, response says {w}x{h}")
        return np.ascontiguousarray(bgr[:, :, ::-1])  # PNG decodes as BGR in OpenCV
    arr = np.frombuffer(data, np.uint8)
    for ch in (3, 4):
        if arr.size == w * h * ch:
            img = arr.reshape(h, w, ch)[:, :, :3]
            return np.ascontiguousarray(img[:, :, ::-1] if raw_bgr else img)
    raise AvosError(f"airsim: raw {what} image has {arr.size} bytes, expected {w}x{h}x3 or x4")


def decode_float(resp: Any, what: str) -> np.ndarray:
    """float32 HxW from a pixels_as_float response (DepthPlanar: metres)."""
    w, h = _checked(resp, what)
    data = resp.get("image_data_float")
    arr = np.asarray(data if data is not None else [], dtype=np.float32)
    if arr.size != w * h:
        raise AvosError(f"airsim: {what} image has {arr.size} floats, expected {w}x{h} = {w * h} "
                        f"(was pixels_as_float honoured?)")
    return arr.reshape(h, w)


_PALETTE_LINE = re.compile(r"^\s*(\d+)\s*[\t ,:]\s*\[?\s*(\d+)\s*,\s*(\d+)\s*,\s*(\d+)\s*\]?\s*$")


def load_palette(path: str | Path) -> dict[int, tuple[int, int, int]]:
    """Segmentation id -> RGB from a file in AirSim's seg_rgbs.txt layout (``ID<TAB>[R, G, B]`` per line)."""
    p = Path(path)
    if not p.is_file():
        raise AvosError(f"simulator.segmentation_palette: file not found: {p}")
    out: dict[int, tuple[int, int, int]] = {}
    for n, line in enumerate(p.read_text().splitlines(), 1):
        if not line.strip():
            continue
        m = _PALETTE_LINE.match(line)
        if not m:
            raise AvosError(f"simulator.segmentation_palette {p}: line {n} is not 'ID [R, G, B]': {line.strip()[:60]!r}")
        out[int(m.group(1))] = (int(m.group(2)), int(m.group(3)), int(m.group(4)))
    return out


def color_mask(rgb: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    return np.all(rgb == np.asarray(color, np.uint8), axis=-1)


def target_mask(seg_rgb: np.ndarray, target_color: Optional[tuple[int, int, int]],
                background: tuple[int, int, int]) -> np.ndarray:
    """Pixels of the target in a segmentation image where only the target carries a non-zero id.

    With the palette colour of the target id, exactly those pixels; without a palette, every
    pixel that is not the colour of id 0.
    """
    if target_color is not None:
        return color_mask(seg_rgb, target_color)
    return ~color_mask(seg_rgb, background)
