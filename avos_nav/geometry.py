"""Camera geometry shared by agents: back-projection (paper eq. 3) and swept-move checks."""
from __future__ import annotations

import numpy as np

from avos_core.types import Intrinsics, Pose


def pixel_rays(intr: Intrinsics, stride: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel grid (v, u) and camera-frame rays with z = 1, subsampled by `stride`."""
    v, u = np.mgrid[0:intr.height:stride, 0:intr.width:stride]
    x = (u + 0.5 - intr.cx) / intr.fx
    y = (v + 0.5 - intr.cy) / intr.fy
    return v, u, np.stack([x, y, np.ones_like(x)], axis=-1)


def backproject(depth: np.ndarray, intr: Intrinsics, pose: Pose, stride: int = 1,
                max_depth: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """World points of valid depth pixels and their flat pixel indices.

    Planar depth D(u, v) gives the camera point D * K^-1 [u, v, 1]; the pose's rotation and
    position take it to the world. Pixels at or beyond `max_depth` (sky, clipped) are dropped.
    """
    key = (intr, stride)
    if key not in _RAYS:
        if len(_RAYS) >= 8:
            _RAYS.clear()
        v, u, rays = pixel_rays(intr, stride)
        _RAYS[key] = (v.shape, rays.reshape(-1, 3), (v * intr.width + u).astype(np.int64).reshape(-1))
    shape, rays, pix = _RAYS[key]
    d = depth[::stride, ::stride][: shape[0], : shape[1]].astype(np.float64).reshape(-1)
    valid = np.isfinite(d) & (d > 0) & (d < max_depth - 1e-3)
    # np.compress: the same rows as rays[valid], several times faster for an (N, 3) array
    cam = np.compress(valid, rays, axis=0) * d[valid][:, None]
    world = cam @ pose.rotation().T + pose.position
    return world, pix[valid]


_RAYS: dict = {}  # (intrinsics, stride) -> (grid shape, camera rays, flat pixel ids), read-only


SLACK = 0.25  # metres: how much nearer than now a move may pass an obstacle it is already closer to than the clearance


def segment_blocked(points: np.ndarray, start: np.ndarray, end: np.ndarray, clearance: float) -> bool:
    """True when the move start -> end passes nearer than `clearance` to a point, and nearer than the
    start already is to the nearest point."""
    if len(points) == 0:
        return False
    seg = np.asarray(end, float) - np.asarray(start, float)
    length2 = float(seg @ seg)
    rel = points - start
    t = np.clip((rel @ seg) / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
    closest = start + t[:, None] * seg
    d2 = np.sum((points - closest) ** 2, axis=1)
    # a move may not come nearer to any point than `clearance`, nor (by more than the points'
    # sampling noise) nearer than the UAV already is: some starts hover 1 m from a wall or the
    # ground, and moving along or away from it must stay possible
    limit = min(clearance, float(np.sqrt(np.min(np.sum(rel * rel, axis=1)))) - SLACK)
    return bool(np.any(d2 < limit * limit)) if limit > 0 else False


def level_frame(world: np.ndarray, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ahead, left, up) of world-frame offsets from the camera (..., 3), in the level body frame."""
    h = pose.heading()
    return world[..., 0] * h[0] + world[..., 1] * h[1], -world[..., 0] * h[1] + world[..., 1] * h[0], world[..., 2]


def from_level_frame(ahead: np.ndarray, left: np.ndarray, up: np.ndarray, pose: Pose) -> np.ndarray:
    """World points (..., 3) at (ahead, left, up) metres from `pose` in the level body frame: the
    inverse of `level_frame` plus the position."""
    h = pose.heading()
    p = pose.position
    ahead, left, up = np.asarray(ahead, float), np.asarray(left, float), np.asarray(up, float)
    return np.stack([p[0] + ahead * h[0] - left * h[1], p[1] + ahead * h[1] + left * h[0], p[2] + up], axis=-1)


def ray_offset(u: float, v: float, intr: Intrinsics, pose: Pose, rng: float) -> tuple[float, float, float]:
    """(ahead, left, up) metres, level body frame, of the point `rng` metres along the ray through
    pixel (u, v): where a region past the depth sensor's clip lies, at the least."""
    ray = np.array([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, 1.0])
    a, l, up = level_frame((ray / np.linalg.norm(ray) * rng) @ pose.rotation().T, pose)
    return float(a), float(l), float(up)


def region_geometry(depth: np.ndarray, intr: Intrinsics, pose: Pose, mask: np.ndarray, max_depth: float = 100.0,
                    stride: int = 2) -> tuple[float | None, tuple[float, float, float] | None, float | None, float | None,
                                              float | None, tuple[float, float, float] | None]:
    """Median straight-line range (metres) to the valid pixels of `mask`, the median offset of
    those points as (ahead, left, up) metres in the agent's level body frame, the region's height
    (metres from its lowest to its highest point; None when the image edge cuts it off), its
    horizontal width (the larger spread of its points along or across the heading), its top
    (metres above the ground, z = 0, of its highest points) and its near low corner (ahead and up
    of its nearest and lowest points, its median left).

    Planar depth understates how far an object off the optical axis is (by up to 1/cos 45 deg at
    the image edge), and success is judged on straight-line distance, so targets are judged by range.
    """
    rows = np.flatnonzero(mask.any(axis=1))
    if len(rows) == 0:
        return None, None, None, None, None, None
    cols = np.flatnonzero(mask[rows[0]:rows[-1] + 1].any(axis=0))  # the other rows hold none of the region
    # the stride grid (rows and columns 0, stride, 2 stride, ...) within the region's box only:
    # the same pixels in the same order as over the whole image, for a fraction of the scan
    r0, c0 = -(-rows[0] // stride) * stride, -(-cols[0] // stride) * stride
    v, u = np.nonzero(mask[r0:rows[-1] + 1:stride, c0:cols[-1] + 1:stride])
    if len(v) == 0:
        r0, c0, stride = rows[0], cols[0], 1
        v, u = np.nonzero(mask[r0:rows[-1] + 1, c0:cols[-1] + 1])
    v, u = v * stride + r0, u * stride + c0
    d = depth[v, u].astype(np.float64)
    ok = np.isfinite(d) & (d > 0) & (d < max_depth - 1e-3)
    if not ok.any():
        return None, None, None, None, None, None
    x = (u[ok] + 0.5 - intr.cx) / intr.fx
    y = (v[ok] + 0.5 - intr.cy) / intr.fy
    cam = np.stack([x, y, np.ones_like(x)], axis=1) * d[ok][:, None]
    world = cam @ pose.rotation().T
    ahead, left, up = level_frame(world, pose)
    cut = rows[0] == 0 or rows[-1] == mask.shape[0] - 1
    (a_lo, l_lo, lo, _), (a_hi, l_hi, hi, _), med = quantiles(
        np.stack([ahead, left, up, d[ok] * np.sqrt(1.0 + x * x + y * y)]), (2, 98))
    return (float(med[3]), (float(med[0]), float(med[1]), float(med[2])),
            None if cut else float(hi - lo), float(max(a_hi - a_lo, l_hi - l_lo)), float(pose.z + hi),
            (float(a_lo), float(med[1]), float(lo)))


def quantiles(rows: np.ndarray, percents: tuple[float, ...]) -> tuple[np.ndarray, ...]:
    """``*np.percentile(rows, percents, axis=1), np.median(rows, axis=1)`` of finite float64 rows, bit
    for bit but for the sign of a zero (numpy's linear method and median formulas, step by step),
    from one np.partition: numpy's three calls cost about twice as much on a region's points."""
    n = rows.shape[1]
    v = (n - 1) * (np.asarray(percents, np.float64) / 100)
    top = v >= n - 1  # numpy reads the last value twice there, weighted by v - (-1)
    prev = np.where(top, n - 1, np.floor(v)).astype(np.intp)
    nxt = np.where(top, n - 1, prev + 1)
    mid = [n // 2 - 1, n // 2] if n % 2 == 0 else [n // 2]
    part = np.partition(rows, np.unique(np.concatenate([prev, nxt, mid])), axis=1)
    a, b, g = part[:, prev].T, part[:, nxt].T, np.where(top, v + 1, v - prev)[:, None]
    diff = b - a
    lerp = np.where(g >= 0.5, b - diff * (1 - g), a + diff * g)
    # np.median is a mean, a sum that starts from +0.0 (so a median of -0.0 is +0.0)
    med = (0.0 + part[:, mid[0]] + part[:, mid[1]]) / 2 if len(mid) == 2 else (0.0 + part[:, mid[0]]) / 1
    return (*lerp, med)


def same_place(a: tuple[float, float, float], b: tuple[float, float, float], radius: float = 5.0,
               share: float = 0.2) -> bool:
    """Whether two (ahead, left, up) offsets from the UAV are one place seen twice: within `radius`
    metres or `share` of b's range (a range estimated from afar errs by metres)."""
    gap = float(np.linalg.norm(np.subtract(a, b)))
    return gap <= max(radius, share * float(np.linalg.norm(b)))
