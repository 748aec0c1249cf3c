"""Which cells an observation sees, and predicted depth images from a map.

A cell is *seen* in an observation when its centre projects into the image, lies in front of
the camera, and is not behind the depth measured at that pixel (plus a margin, since a
voxel's centre sits up to half a cell behind the surface the ray hit). A pixel at the depth
clip (sky) sees everything up to the clip.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from avos_core.types import Intrinsics, Observation, Pose


def project(points: np.ndarray, pose: Pose, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel coordinates (u, v) and planar depth z of world points in the camera of `pose`."""
    cam = (np.asarray(points, np.float64) - pose.position) @ pose.rotation()
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = intr.fx * cam[:, 0] / z + intr.cx
        v = intr.fy * cam[:, 1] / z + intr.cy
    return u, v, z


def visible_in_depth(points: np.ndarray, depth: np.ndarray, intr: Intrinsics, pose: Pose,
                     max_depth: float = 100.0, margin: float = 0.0, near: float = 0.1) -> np.ndarray:
    """Bool mask of the points seen in a depth image taken at `pose` (see module docstring).

    `depth` may be smaller than `intr` (a min-pooled or rendered image): pixels are scaled.
    """
    n = len(points)
    if n == 0:
        return np.zeros(0, bool)
    u, v, z = project(points, pose, intr)
    h, w = depth.shape
    sx, sy = w / intr.width, h / intr.height
    ok = (z > near) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height) & (z <= max_depth)
    out = np.zeros(n, bool)
    if not np.any(ok):
        return out
    ui = np.minimum((u[ok] * sx).astype(np.int64), w - 1)
    vi = np.minimum((v[ok] * sy).astype(np.int64), h - 1)
    d = depth[vi, ui]
    sky = ~np.isfinite(d) | (d >= max_depth - 1e-3)
    out[np.flatnonzero(ok)] = sky | (z[ok] <= d + margin)
    return out


def visible_in_observation(points: np.ndarray, obs: Observation, margin: float = 0.0) -> np.ndarray:
    """`visible_in_depth` with the observation's own depth image, intrinsics and pose."""
    return visible_in_depth(points, obs.depth, obs.intrinsics, obs.pose, obs.max_depth, margin)


def render_depth(points: np.ndarray, size: float, pose: Pose, intr: Intrinsics, max_depth: float = 100.0,
                 max_splat: int = 4) -> np.ndarray:
    """A planar depth image (at `intr`'s resolution) of cubes of edge `size` centred on `points`.

    Each cube is splatted as a square of its projected size (capped at `max_splat` pixels
    radius) into a z-buffer; empty pixels read `max_depth` (nothing known there). Used to
    predict what a pose would see from the agent's own occupancy map.
    """
    img = np.full(intr.height * intr.width, max_depth, np.float64)
    if len(points) == 0:
        return img.reshape(intr.height, intr.width)
    u, v, z = project(points, pose, intr)
    front = (z > 0.1) & (z < max_depth)
    half = size / 2.0
    r = np.ceil(intr.fx * half / np.maximum(z, 1e-3)).astype(np.int64)
    ok = front & (u > -r) & (u < intr.width + r) & (v > -r) & (v < intr.height + r)
    u, v, zz, r = u[ok].astype(np.int64), v[ok].astype(np.int64), np.maximum(z[ok] - half, 0.1), np.minimum(r[ok], max_splat)
    for rad in range(0, max_splat + 1):
        sel = r == rad if rad < max_splat else r >= rad
        if not np.any(sel):
            continue
        us, vs, zs = u[sel], v[sel], zz[sel]
        for dv in range(-rad, rad + 1):
            for du in range(-rad, rad + 1):
                uu, vv = us + du, vs + dv
                inb = (uu >= 0) & (uu < intr.width) & (vv >= 0) & (vv < intr.height)
                np.minimum.at(img, vv[inb] * intr.width + uu[inb], zs[inb])
    return img.reshape(intr.height, intr.width)


def min_pool(depth: np.ndarray, factor: int) -> np.ndarray:
    """Depth image downsampled by `factor` keeping the nearest surface of each block."""
    if factor <= 1:
        return depth
    h, w = depth.shape
    hh, ww = h // factor, w // factor
    return depth[: hh * factor, : ww * factor].reshape(hh, factor, ww, factor).min(axis=(1, 3))


def in_view_cone(points: np.ndarray, pose: Pose, intr: Intrinsics, max_range: Optional[float] = None) -> np.ndarray:
    """Points inside the camera frustum (no occlusion test), optionally within `max_range`."""
    u, v, z = project(points, pose, intr)
    ok = (z > 0.1) & (u >= 0) & (u < intr.width) & (v >= 0) & (v < intr.height)
    if max_range is not None:
        ok &= np.linalg.norm(np.asarray(points) - pose.position, axis=1) <= max_range
    return ok
