"""Ray-cast rendering of a city: RGB, planar depth, instance and semantic ids from the same rays.

One Open3D `RaycastingScene.cast_rays` call per frame; everything after it is numpy gathers
over per-triangle tables prepared once per city: the affine map from the hit's barycentric
coordinates to atlas pixels (textures, repeated tiles), the Lambertian shade of the triangle
under the sun, its instance and class ids. The sky is a gradient on the ray elevation, and a
light haze blends distant surfaces toward the horizon colour.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from avos_core.types import Intrinsics, Pose
from plugins.citysim.city import CLS, GROUND_Z, City

MAX_DEPTH = 100.0
SUN = np.array([math.cos(math.radians(50)) * math.cos(math.radians(-60)),
                math.cos(math.radians(50)) * math.sin(math.radians(-60)), math.sin(math.radians(50))])
AMBIENT, DIFFUSE = 0.5, 0.6
SKY_TOP = np.array([96, 150, 215], np.float32)
SKY_HORIZON = np.array([196, 214, 230], np.float32)
HAZE_M = 900.0  # distance at which surfaces are 1/e toward the horizon colour
HORIZON16 = SKY_HORIZON.astype(np.uint16)
GROUND_RGB = (84, 138, 62)  # the fields around the generated area


class _Tables:
    """Per-triangle arrays of a city, shared by every renderer of that city.

    Row `n` (one past the last triangle) stands for "no triangle hit": Open3D reports misses as
    primitive id 2**32 - 1, and `np.minimum(prim, n)` maps them there with one operation.
    """

    def __init__(self, city: City):
        A = city.tri_attr
        n = len(A)
        W = city.atlas.shape[1]
        self.n, self.atlas_w = n, W
        tex = np.zeros((n + 1, 8), np.float32)
        tex[:n, 0:6] = A[:, 0:6]
        tex[:n, 6:8] = np.maximum(A[:, 8:10], 1.0)
        tex[n, 6:8] = 1.0
        self.tex = tex
        self.origin = np.zeros(n + 1, np.int32)  # flat atlas index of the tile's top-left pixel
        self.origin[:n] = A[:, 7].astype(np.int32) * W + A[:, 6].astype(np.int32)
        shade = np.clip(AMBIENT + DIFFUSE * np.maximum(0.0, A[:, 10:13] @ SUN), 0.0, 1.15)
        self.shade = np.zeros(n + 1, np.uint16)  # fixed point, 256 = 1.0
        self.shade[:n] = np.round(shade * 256).astype(np.uint16)
        self.inst = np.full(n + 1, -1, np.int32)
        self.inst[:n] = city.tri_ids[:, 0]
        self.cls = np.full(n + 1, -1, np.int32)
        self.cls[:n] = city.tri_ids[:, 1]
        self.atlas_flat = city.atlas.reshape(-1, 3)
        self.ground_id = int(getattr(city, "outskirts_id", -1))
        self.ground_cls = CLS["lawn"]
        g = np.array(GROUND_RGB, np.float32) * float(np.clip(AMBIENT + DIFFUSE * SUN[2], 0, 1.15))
        self.ground_rgb = g
        # haze weight by distance bucket (0.5 m), fixed point 0..256
        d = np.arange(0, 4000, 0.5, dtype=np.float32)
        self.haze = np.round((1.0 - np.exp(-d / HAZE_M)) * 256).astype(np.uint16)


_TABLES: dict[int, _Tables] = {}


def tables(city: City) -> _Tables:
    key = id(city)
    t = _TABLES.get(key)
    if t is None or t.n != len(city.tri_attr):
        t = _TABLES[key] = _Tables(city)
    return t


class Renderer:
    """Renders one city with one camera; `nthreads` 0 lets Open3D use every core."""

    def __init__(self, city: City, intrinsics: Optional[Intrinsics] = None, nthreads: int = 0, haze: bool = True):
        self.city = city
        self.intr = intrinsics or Intrinsics()
        self.nthreads = int(nthreads)
        self.haze = haze
        self.t = tables(city)
        i = self.intr
        v, u = np.mgrid[0:i.height, 0:i.width]
        # camera-frame rays with z = 1, so the ray parameter of a hit is its planar depth
        self.cam_rays = np.stack([(u + 0.5 - i.cx) / i.fx, (v + 0.5 - i.cy) / i.fy, np.ones(u.shape)], -1)\
            .reshape(-1, 3).astype(np.float32)
        self.ray_norm = np.linalg.norm(self.cam_rays, axis=1).astype(np.float32)
        self._rays = np.empty((len(self.cam_rays), 6), np.float32)

    def _cast(self, pose: Pose) -> dict:
        import open3d as o3d

        R = pose.rotation().astype(np.float32)
        self._rays[:, 0:3] = pose.position.astype(np.float32)
        np.matmul(self.cam_rays, R.T, out=self._rays[:, 3:6])
        return self.city.raycasting_scene.cast_rays(o3d.core.Tensor.from_numpy(self._rays), nthreads=self.nthreads)

    def _hits(self, pose: Pose):
        """Cast the frame: raw answer, planar depth t (inf = nothing), triangle row, ground-plane pixels."""
        ans = self._cast(pose)
        t = ans["t_hit"].numpy()
        prim = np.minimum(ans["primitive_ids"].numpy(), self.t.n)
        miss = np.flatnonzero(prim == self.t.n)
        dz = self._rays[miss, 5]
        down = (dz < -1e-6) & (self.t.ground_id >= 0)
        ground = miss[down]
        if len(ground):
            t = t.copy() if not t.flags.writeable else t
            t[ground] = (GROUND_Z - self._rays[ground, 2]) / dz[down]
        return ans, t, prim, ground

    def render(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(rgb HxWx3 uint8, planar depth HxW float32 clipped at 100 m, instance HxW int32, semantic HxW int32)."""
        i, tb = self.intr, self.t
        ans, t, prim, ground = self._hits(pose)
        uv = ans["primitive_uvs"].numpy()
        m = tb.tex[prim]
        b1, b2 = uv[:, 0], uv[:, 1]
        s = m[:, 0] + b1 * m[:, 1] + b2 * m[:, 2]
        q = m[:, 3] + b1 * m[:, 4] + b2 * m[:, 5]
        idx = tb.origin[prim] + np.fmod(q, m[:, 7]).astype(np.int32) * tb.atlas_w + np.fmod(s, m[:, 6]).astype(np.int32)
        col = tb.atlas_flat[idx].astype(np.uint16)
        col *= tb.shade[prim][:, None]
        col >>= 8
        miss = np.flatnonzero(prim == tb.n)
        if len(ground):
            col[ground] = tb.ground_rgb.astype(np.uint16)
        if self.haze:
            dist = t * self.ray_norm
            np.minimum(dist, 3999.0, out=dist, where=np.isfinite(dist))
            dist[~np.isfinite(dist)] = 0.0
            f = tb.haze[(dist * 2.0).astype(np.int32)][:, None]
            col = (col * (256 - f) + HORIZON16 * f) >> 8
        np.minimum(col, 255, out=col)
        rgb = col.astype(np.uint8)
        sky = np.setdiff1d(miss, ground, assume_unique=True)
        if len(sky):
            dz = np.clip(self._rays[sky, 5] / self.ray_norm[sky], 0.0, 1.0)[:, None] ** 0.6
            rgb[sky] = (SKY_HORIZON * (1.0 - dz) + SKY_TOP * dz).astype(np.uint8)
        depth = np.minimum(t, MAX_DEPTH).astype(np.float32)
        inst = tb.inst[prim]
        sem = tb.cls[prim]
        if len(ground):
            inst[ground] = tb.ground_id
            sem[ground] = tb.ground_cls
        H, W = i.height, i.width
        return rgb.reshape(H, W, 3), depth.reshape(H, W), inst.reshape(H, W), sem.reshape(H, W)

    def instance(self, pose: Pose) -> np.ndarray:
        """The instance image alone (what the oracle needs)."""
        _, _, prim, ground = self._hits(pose)
        inst = self.t.inst[prim]
        inst[ground] = self.t.ground_id
        return inst.reshape(self.intr.height, self.intr.width)

    def count_visible(self, pose: Pose, object_id: int) -> int:
        """Pixels of `object_id` that are the first hit of their ray (i.e. seen, unoccluded)."""
        return int(np.count_nonzero(self.instance(pose) == int(object_id)))


def look_at(eye, target) -> Pose:
    """The pose at `eye` whose optical axis points at `target` (yaw and pitch in degrees)."""
    d = np.asarray(target, float) - np.asarray(eye, float)
    yaw = math.degrees(math.atan2(d[1], d[0]))
    pitch = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
    return Pose(float(eye[0]), float(eye[1]), float(eye[2]), yaw, pitch)


def close_up_pose(city: City, object_id: int) -> Pose:
    """A viewpoint from which the object fills a good part of a 90-degree view, with context.

    Candidates lie in front of the object (its `facing`; a blade sign is seen side-on), then
    at growing angles off it, at a distance of about its size and a few metres up; each is
    scored on a small render by the object's unoccluded pixels (capped at 45 % of the frame so
    that some surroundings stay in view). Eyes inside or against geometry are skipped.
    """
    o = city.object(object_id)
    size = o.aabb_max - o.aabb_min
    extent = float(max(size[0], size[1], size[2] * 1.3, 1.0))
    target = o.center.copy()
    facing = o.attrs.get("facing")
    if o.attrs.get("orientation") == "perpendicular" and facing is not None:
        facing = facing + 90.0
    base = math.radians(facing) if facing is not None else math.radians(-135.0)
    small = Intrinsics().scaled(80, 60)
    renderer = Renderer(city, small)
    total = small.width * small.height
    best = None
    angles, ups = (0.0, 0.45, -0.45, 0.9, -0.9, 1.35, -1.35, math.pi), (0.3, 0.1, 0.6)
    if o.category == "vehicle":  # a three-quarter view from above shows paint, roof and sides
        angles, ups = (0.7, -0.7, 1.57, -1.57, 2.4, -2.4, 0.0, math.pi), (0.55, 0.8, 0.3)
    for da in angles:
        for scale in (1.1, 0.75, 1.6):
            dist = float(np.clip(extent * scale * (1.3 if o.category == "vehicle" else 1.0), 2.5, 60.0))
            for up in ups:
                a = base + da
                eye = target + np.array([math.cos(a) * dist, math.sin(a) * dist, 0.0])
                eye[2] = max(target[2] + dist * up, 1.2)
                if not city.point_clear(eye[None], 0.3)[0]:
                    continue
                pose = look_at(eye, target)
                n = renderer.count_visible(pose, object_id)
                score = min(n, 0.45 * total)
                if best is None or score > best[0]:
                    best = (score, pose)
            if best is not None and best[0] >= 0.12 * total:  # good enough at the preferred angle
                return best[1]
    if best is None:
        return look_at(target + np.array([math.cos(base), math.sin(base), 0.6]) * extent * 1.2, target)
    return best[1]


def target_image(city: City, object_id: int, width: int = 640, height: int = 480) -> np.ndarray:
    """A close-up RGB view of the object with some context around it (like the CityAVOS target images)."""
    pose = close_up_pose(city, object_id)
    rgb, _, _, _ = Renderer(city, Intrinsics().scaled(width, height)).render(pose)
    return rgb
