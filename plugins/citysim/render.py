"""Ray-cast rendering of a city: RGB, planar depth, instance and semantic ids from the same rays.

One Open3D `RaycastingScene.cast_rays` call per frame; everything after it is numpy gathers
over per-triangle tables prepared once per city: the affine map from the hit's barycentric
coordinates to atlas pixels (textures, repeated tiles), the Lambertian shade of the triangle
under the sun, its instance and class ids. The sky is a gradient on the ray elevation, and a
light haze blends distant surfaces toward the horizon colour. Optional sun shadows cast one
occlusion ray per lit pixel.
"""
from __future__ import annotations

import contextlib
import math
import threading
from typing import Optional

import numpy as np

from avos_core.types import Intrinsics, Pose
from avos_plugins.citysim.city import CLS, GROUND_Z, City

MAX_DEPTH = 100.0
SUN = np.array([math.cos(math.radians(50)) * math.cos(math.radians(-60)),
                math.cos(math.radians(50)) * math.sin(math.radians(-60)), math.sin(math.radians(50))])
AMBIENT, DIFFUSE = 0.5, 0.6
SKY_TOP = np.array([96, 150, 215], np.float32)
SKY_HORIZON = np.array([196, 214, 230], np.float32)
HAZE_M = 700.0  # distance beyond HAZE_NEAR at which surfaces are 1/e toward the horizon colour
HORIZON16 = SKY_HORIZON.astype(np.uint16)
HAZE_NEAR, HAZE_FAR = 60.0, 3999.0  # metres: no haze nearer than HAZE_NEAR; the table ends at HAZE_FAR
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
        # one row per triangle: the affine barycentric -> tile-pixel map (6 floats), then two int32
        # stored in float32 slots: the flat atlas index of the tile's corner, and the wrap masks
        # (tile side - 1 for power-of-two tiles, 0xFFFF = no wrap needed) packed as low | high << 16
        tab = np.zeros((n + 1, 8), np.float32)
        tab[:n, 0:6] = A[:, 0:6]
        ti = tab.view(np.int32)
        tw, th = A[:, 8].astype(np.int64), A[:, 9].astype(np.int64)
        ti[:n, 6] = A[:, 7].astype(np.int32) * W + A[:, 6].astype(np.int32)
        mw = np.where(tw & (tw - 1) == 0, tw - 1, 0xFFFF)
        mh = np.where(th & (th - 1) == 0, th - 1, 0xFFFF)
        ti[:n, 7] = (mw | (mh << 16)).astype(np.int32)
        self.tab = tab
        self.normal = np.zeros((n + 1, 3), np.float32)
        self.normal[:n] = A[:, 10:13]
        self.ambient16 = np.uint16(round(AMBIENT * 256))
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
        d = np.arange(0, HAZE_FAR + 1.0, 0.5, dtype=np.float32)
        self.haze = np.round((1.0 - np.exp(-np.maximum(d - HAZE_NEAR, 0.0) / HAZE_M)) * 256).astype(np.uint16)


def tables(city: City) -> _Tables:
    """The city's render tables, built once and kept on the city (so they die with it)."""
    t = getattr(city, "_render_tables", None)
    if t is None:
        t = city._render_tables = _Tables(city)
    return t


_BLAS = None
_BLAS_LOCK = threading.Lock()


@contextlib.contextmanager
def one_blas_thread():
    """A context in which numpy's BLAS runs on the calling thread only.

    The frame's (N, 3) x (3, 3) ray rotation is a BLAS sgemm; multi-threaded, OpenBLAS wakes its
    workers for it and they spin after it returns, taking the cores the ray cast that follows
    needs (about 3x the frame time on two busy cores). One thread gives the same bits (tested).
    The limit is process-wide, so renderers on several threads take turns (a millisecond each):
    overlapping limits would restore each other's saved thread counts in the wrong order.
    """
    global _BLAS
    if _BLAS is None:
        try:
            from threadpoolctl import ThreadpoolController

            _BLAS = ThreadpoolController()
        except Exception:  # threadpoolctl comes with scikit-learn; without it, BLAS keeps its threads
            _BLAS = False
    if _BLAS is False:
        yield
        return
    with _BLAS_LOCK, _BLAS.limit(limits=1, user_api="blas"):
        yield


class Renderer:
    """Renders one city with one camera; `nthreads` 0 lets Open3D use every core."""

    def __init__(self, city: City, intrinsics: Optional[Intrinsics] = None, nthreads: int = 0, haze: bool = True,
                 shadows: bool = False):
        self.city = city
        self.intr = intrinsics or Intrinsics()
        self.nthreads = int(nthreads)
        self.haze = haze
        self.shadows = shadows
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
        with one_blas_thread():
            np.matmul(self.cam_rays, R.T, out=self._rays[:, 3:6])
        return self.city.raycasting_scene.cast_rays(o3d.core.Tensor.from_numpy(self._rays), nthreads=self.nthreads)

    def _hits(self, pose: Pose):
        """Cast the frame: raw answer, planar depth t (inf = nothing), triangle row, ground-plane
        pixels, sky pixels (the misses that are not ground; both sorted flat indices)."""
        ans = self._cast(pose)
        t = ans["t_hit"].numpy()
        prim = np.minimum(ans["primitive_ids"].numpy(), self.t.n)
        miss = np.flatnonzero(prim == self.t.n)
        dz = self._rays[miss, 5]
        down = (dz < -1e-6) & (self.t.ground_id >= 0)
        ground = miss[down]
        sky = miss[~down]
        if len(ground):
            t = t.copy() if not t.flags.writeable else t
            t[ground] = (GROUND_Z - self._rays[ground, 2]) / dz[down]
        return ans, t, prim, ground, sky

    def render(self, pose: Pose) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(rgb HxWx3 uint8, planar depth HxW float32 clipped at 100 m, instance HxW int32, semantic HxW int32)."""
        i, tb = self.intr, self.t
        ans, t, prim, ground, sky = self._hits(pose)
        uv = ans["primitive_uvs"].numpy()
        # np.take along axis 0 is several times faster than fancy indexing for row gathers
        m = np.take(tb.tab, prim, axis=0)
        mi = m.view(np.int32)
        b1, b2 = uv[:, 0], uv[:, 1]
        s = (m[:, 0] + b1 * m[:, 1] + b2 * m[:, 2]).astype(np.int32)  # >= 0, so truncation is floor
        q = (m[:, 3] + b1 * m[:, 4] + b2 * m[:, 5]).astype(np.int32)
        masks = mi[:, 7]
        s &= masks & 0xFFFF
        q &= masks >> 16
        q *= tb.atlas_w
        q += s
        q += mi[:, 6]
        col = np.take(tb.atlas_flat, q, axis=0).astype(np.uint16)
        shade = np.take(tb.shade, prim)
        if self.shadows:
            shade[self._in_shadow(t, prim)] = tb.ambient16
        col *= shade[:, None]
        col >>= 8
        if len(ground):
            col[ground] = tb.ground_rgb.astype(np.uint16)
        if self.haze:
            # haze starts at HAZE_NEAR: close views skip it, far ones blend the whole frame at once
            d2 = np.minimum(t * self.ray_norm, HAZE_FAR)
            far = np.flatnonzero(d2 > HAZE_NEAR)
            if 0 < len(far) < len(d2) // 3:
                f = tb.haze[(d2[far] * 2.0).astype(np.int32)][:, None]
                col[far] = (col[far] * (256 - f) + HORIZON16 * f) >> 8
            elif len(far):
                f = tb.haze[(d2 * 2.0).astype(np.int32)][:, None]
                col *= 256 - f
                col += HORIZON16 * f
                col >>= 8
        np.minimum(col, 255, out=col)
        rgb = col.astype(np.uint8)
        if len(sky):
            dz = np.clip(self._rays[sky, 5] / self.ray_norm[sky], 0.0, 1.0) ** 0.6
            up = 1.0 - dz
            # one channel at a time: broadcasting over a 3-wide axis is twice as slow, same bytes
            for c in range(3):
                rgb[:, c][sky] = (SKY_HORIZON[c] * up + SKY_TOP[c] * dz).astype(np.uint8)
        depth = np.minimum(t, MAX_DEPTH).astype(np.float32)
        inst = np.take(tb.inst, prim)
        sem = np.take(tb.cls, prim)
        if len(ground):
            inst[ground] = tb.ground_id
            sem[ground] = tb.ground_cls
        H, W = i.height, i.width
        return rgb.reshape(H, W, 3), depth.reshape(H, W), inst.reshape(H, W), sem.reshape(H, W)

    def _in_shadow(self, t: np.ndarray, prim: np.ndarray) -> np.ndarray:
        """Pixels (flat indices) whose surface point sees no sun: one occlusion ray each toward it."""
        import open3d as o3d

        tb = self.t
        lit = np.flatnonzero((prim < tb.n) & (np.take(tb.shade, prim) > tb.ambient16))
        if len(lit) == 0:
            return lit
        d = self._rays[lit, 3:6]
        nrm = tb.normal[prim[lit]]
        # start a little off the surface, on the side the camera sees
        side = np.where(np.sum(nrm * d, axis=1) > 0, -1.0, 1.0).astype(np.float32)[:, None]
        rays = np.empty((len(lit), 6), np.float32)
        rays[:, 0:3] = self._rays[lit, 0:3] + d * t[lit, None] + nrm * (0.02 * side)
        rays[:, 3:6] = SUN.astype(np.float32)
        occ = self.city.raycasting_scene.test_occlusions(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)
        return lit[occ.numpy().astype(bool)]

    def instance(self, pose: Pose) -> np.ndarray:
        """The instance image alone (what the oracle needs)."""
        _, _, prim, ground, _ = self._hits(pose)
        inst = np.take(self.t.inst, prim)
        inst[ground] = self.t.ground_id
        return inst.reshape(self.intr.height, self.intr.width)

    def count_visible(self, pose: Pose, object_id: int) -> int:
        """Pixels of `object_id` that are the first hit of their ray (i.e. seen, unoccluded).

        Only the pixels inside the projection of the object's box can see it, so only those
        rays are cast (all of them when the box straddles the camera plane).
        """
        import open3d as o3d

        obj = self.city.object(object_id)
        if obj.attrs.get("outskirts"):  # the analytic ground plane has no triangles to cast at
            return int(np.count_nonzero(self.instance(pose) == obj.id))
        pix = self._box_pixels(pose, obj)
        if len(pix) == 0:
            return 0
        rays = np.empty((len(pix), 6), np.float32)
        rays[:, 0:3] = pose.position.astype(np.float32)
        with one_blas_thread():
            np.matmul(self.cam_rays[pix], pose.rotation().astype(np.float32).T, out=rays[:, 3:6])
        ans = self.city.raycasting_scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=self.nthreads)
        prim = np.minimum(ans["primitive_ids"].numpy(), self.t.n)
        return int(np.count_nonzero(self.t.inst[prim] == int(object_id)))

    def _box_pixels(self, pose: Pose, obj) -> np.ndarray:
        i = self.intr
        lo, hi = np.asarray(obj.aabb_min, float), np.asarray(obj.aabb_max, float)
        if not np.all(np.isfinite(lo)):
            return np.arange(i.width * i.height)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        cam = (corners - pose.position) @ pose.rotation()
        if np.all(cam[:, 2] <= 1e-3):
            return np.zeros(0, np.int64)
        if np.any(cam[:, 2] <= 1e-3):
            return np.arange(i.width * i.height)
        u = i.fx * cam[:, 0] / cam[:, 2] + i.cx
        v = i.fy * cam[:, 1] / cam[:, 2] + i.cy
        u0, u1 = max(int(np.floor(u.min())) - 1, 0), min(int(np.ceil(u.max())) + 1, i.width)
        v0, v1 = max(int(np.floor(v.min())) - 1, 0), min(int(np.ceil(v.max())) + 1, i.height)
        if u0 >= u1 or v0 >= v1:
            return np.zeros(0, np.int64)
        vv, uu = np.mgrid[v0:v1, u0:u1]
        return (vv * i.width + uu).reshape(-1)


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


def target_image(city: City, object_id: int, width: int = 640, height: int = 480, shadows: bool = False,
                 renderer: str = "raycast") -> np.ndarray:
    """A close-up RGB view of the object with some context around it (like the CityAVOS target images).

    The viewpoint search always ray-casts (small frames, only the box's pixels); `renderer`
    ("raycast" or "raster", see `avos_plugins.citysim.raster`) draws the image itself."""
    pose = close_up_pose(city, object_id)
    if renderer == "raycast":
        r = Renderer(city, Intrinsics().scaled(width, height), shadows=shadows)
    else:
        from avos_plugins.citysim.raster import make_renderer

        r = make_renderer(renderer, city, Intrinsics().scaled(width, height), shadows=shadows)
    rgb, _, _, _ = r.render(pose)
    return rgb
