"""The simulator's visibility oracle, restricted to the rays that can hit the target.

`Renderer.count_visible` casts all 640x480 rays to count one object's pixels. Only rays that
pass through the object's bounding box can hit it, so this casts just the pixels inside the
box's projection, with rays built exactly as the renderer builds them (bit-identical). The count equals the full render's
(a test checks it); generation needs thousands of these checks.
"""
from __future__ import annotations

import numpy as np

from avos_core.types import Pose


# the 12 edges of a box whose corners are numbered x * 4 + y * 2 + z
EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])


class VisibleCounter:
    def __init__(self, city, renderer):
        self.city = city
        self.intr = renderer.intr
        self.cam_rays = renderer.cam_rays
        self.inst = np.append(city.tri_ids[:, 0].astype(np.int64), -1)

    def _pixels(self, pose: Pose, obj) -> np.ndarray:
        """Flat indices of the pixels inside the box's projection (all pixels when it straddles the camera)."""
        i = self.intr
        lo, hi = np.asarray(obj.aabb_min, float), np.asarray(obj.aabb_max, float)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        cam = (corners - pose.position) @ pose.rotation()
        near = 1e-3
        if np.any(cam[:, 2] < near):
            # the part of the box in front of the camera is the hull of its corners there and of
            # the points where its edges cross the near plane
            a, b = cam[EDGES[:, 0]], cam[EDGES[:, 1]]
            cross = (a[:, 2] - near) * (b[:, 2] - near) < 0
            t = (near - a[cross, 2]) / (b[cross, 2] - a[cross, 2])
            cam = np.concatenate([cam[cam[:, 2] >= near], a[cross] + t[:, None] * (b[cross] - a[cross])])
            if len(cam) == 0:
                return np.zeros(0, np.int64)
        u = i.fx * cam[:, 0] / cam[:, 2] + i.cx
        v = i.fy * cam[:, 1] / cam[:, 2] + i.cy
        # two pixels of margin: the pixel rays sample pixel centres, the box edges fall anywhere
        u0, u1 = max(int(np.floor(u.min())) - 2, 0), min(int(np.ceil(u.max())) + 2, i.width)
        v0, v1 = max(int(np.floor(v.min())) - 2, 0), min(int(np.ceil(v.max())) + 2, i.height)
        if u0 >= u1 or v0 >= v1:
            return np.zeros(0, np.int64)
        vv, uu = np.mgrid[v0:v1, u0:u1]
        return (vv * i.width + uu).reshape(-1)

    def count(self, pose: Pose, obj) -> int:
        """Unoccluded pixels of `obj`, equal to `Renderer.count_visible(pose, obj.id)`."""
        return self._count(pose, obj, self._pixels(pose, obj))

    def visible(self, pose: Pose, obj, min_pixels: int) -> bool:
        """`count(...) >= min_pixels`, deciding from every 4th pixel first when that already suffices."""
        pix = self._pixels(pose, obj)
        if len(pix) >= 4 * min_pixels and self._count(pose, obj, pix[::4]) >= min_pixels:
            return True
        return self._count(pose, obj, pix) >= min_pixels

    def _count(self, pose: Pose, obj, pix: np.ndarray) -> int:
        import open3d as o3d

        if len(pix) == 0:
            return 0
        R = pose.rotation().astype(np.float32)
        rays = np.empty((len(pix), 6), np.float32)
        rays[:, 0:3] = pose.position.astype(np.float32)
        # the same call shape as Renderer._cast (float32 matmul into a strided output), so the
        # directions are bit-identical to the ones the simulator casts
        np.matmul(self.cam_rays[pix], R.T, out=rays[:, 3:6])
        ans = self.city.raycasting_scene.cast_rays(o3d.core.Tensor.from_numpy(rays), nthreads=1)
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(ans["t_hit"].numpy())
        prim = np.where(hit, prim, len(self.inst) - 1)
        return int(np.count_nonzero(self.inst[prim] == int(obj.id)))
