"""What a generated city is: its objects, one triangle mesh, the texture atlas, and the queries on them.

`City` is what the renderers, the simulator and the benchmark generator read; `CityObject` is one
object with an instance id and a class of `VOCABULARY`. All geometry is one triangle soup (see
`avos_plugins.citysim.mesh`) that the renderers and the move checks share. Cities are made by
`avos_plugins.citysim.builder` (`build_city(scene_id, seed)`); nothing here depends on how.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from avos_core.types import SceneInfo
from avos_plugins.citysim.scenes import SceneSpec

VOCABULARY: tuple[str, ...] = (
    "road", "sidewalk", "parking lot", "lawn", "building", "shop", "signboard", "billboard", "poster", "sign",
    "pole", "car", "police car", "truck", "jeep", "bus station", "garbage station", "vending machine",
    "fire hydrant", "bench", "pavilion", "railing", "cabinet", "tree",
)
CLS = {c: i for i, c in enumerate(VOCABULARY)}

# The CityAVOS target category of each class (None: context only, never a target).
CATEGORY_OF: dict[str, Optional[str]] = {
    "building": "building", "shop": "shop", "car": "vehicle", "police car": "vehicle", "truck": "vehicle",
    "jeep": "vehicle", "billboard": "billboard", "poster": "billboard", "sign": "sign", "signboard": "sign",
    "bus station": "facility", "garbage station": "facility", "vending machine": "facility",
    "fire hydrant": "facility", "bench": "facility", "pavilion": "facility", "railing": "facility",
    "cabinet": "facility",
}
GROUND_Z = -0.03  # height of the open fields around the generated area (an analytic plane)
SIDEWALK_Z = 0.15  # height of the sidewalks' tops: kerbs, street furniture and block contents stand on it
MOVE_CHUNK = 20000  # segments per batch in City.moves_blocked


@dataclass
class CityObject:
    """One object of the city (one instance id, one class of `VOCABULARY`)."""

    id: int
    cls: str
    name: Optional[str] = None
    color: Optional[str] = None
    center: np.ndarray = field(default_factory=lambda: np.zeros(3))
    aabb_min: np.ndarray = field(default_factory=lambda: np.zeros(3))
    aabb_max: np.ndarray = field(default_factory=lambda: np.zeros(3))
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def category(self) -> Optional[str]:
        return CATEGORY_OF.get(self.cls)


class City:
    """A generated city: objects, one triangle mesh with per-triangle attributes, the texture atlas.

    `seed` is the seed the city was generated from, `outskirts_id` the id of the open fields
    around it (the renderers' analytic ground plane; -1 when there are none) and `extent` the
    generated area (x0, y0, x1, y1): the scene bounds plus the spec's margin. `closed` (T,) bool marks
    the triangles that bound a closed volume (`MeshBuilder.closed`; default: none do).
    """

    vocabulary: tuple[str, ...] = VOCABULARY

    def __init__(self, spec: SceneSpec, seed: int, objects: list[CityObject], vertices: np.ndarray,
                 triangles: np.ndarray, tri_attr: np.ndarray, tri_ids: np.ndarray, atlas: np.ndarray, *,
                 outskirts_id: int, extent: tuple[float, float, float, float], closed: Optional[np.ndarray] = None):
        self.spec, self.seed = spec, int(seed)
        self.scene: SceneInfo = spec.info()
        self.outskirts_id, self.extent = int(outskirts_id), extent
        self.objects = objects
        self._by_id = {o.id: o for o in objects}
        self.vertices, self.triangles = vertices, triangles
        self.tri_attr, self.tri_ids = tri_attr, tri_ids
        self.closed = np.zeros(len(triangles), bool) if closed is None else np.asarray(closed, bool)
        self.atlas = atlas
        self._rc = None
        self._lock = threading.Lock()

    def object(self, object_id: int) -> CityObject:
        try:
            return self._by_id[int(object_id)]
        except KeyError:
            raise KeyError(f"city {self.scene.scene_id}/{self.seed} has no object id {object_id}") from None

    def objects_of(self, *classes: str) -> list[CityObject]:
        return [o for o in self.objects if o.cls in classes]

    def nearest_object(self, point, classes: Optional[tuple[str, ...]] = None) -> CityObject:
        """The object whose AABB is closest to `point` (among `classes` when given)."""
        objs = [o for o in self.objects if classes is None or o.cls in classes]
        lo = np.array([o.aabb_min for o in objs])
        hi = np.array([o.aabb_max for o in objs])
        p = np.asarray(point, float)
        gap = np.linalg.norm(np.maximum(0, np.maximum(lo - p, p - hi)), axis=1)
        centre = np.linalg.norm((lo + hi) / 2 - p, axis=1)
        return objs[int(np.lexsort((centre, gap))[0])]

    @property
    def raycasting_scene(self):
        """The Open3D RaycastingScene of the city (built on first use, shared by renderers)."""
        with self._lock:
            if self._rc is None:
                import open3d as o3d

                rc = o3d.t.geometry.RaycastingScene()
                rc.add_triangles(o3d.core.Tensor(self.vertices), o3d.core.Tensor(self.triangles))
                self._rc = rc
            return self._rc

    def moves_blocked(self, P0, P1, clearance: float) -> np.ndarray:
        """(N,) bool: does the straight move P0[i] -> P1[i] pass within `clearance` of any surface?

        Segments whose middle is farther from every surface than half their length plus the
        clearance are clear at once. For the others, a ray along the segment catches any crossing
        exactly, and distance queries at points spaced clearance / 2 along it catch near misses
        (a surface closer than clearance - clearance / 4 to the path is always found). Bounds
        are the simulator's business, not this test's.
        """
        import open3d as o3d

        P0 = np.asarray(P0, np.float64).reshape(-1, 3)
        P1 = np.asarray(P1, np.float64).reshape(-1, 3)
        n = len(P0)
        if n == 0:
            return np.zeros(0, bool)
        if n > MOVE_CHUNK:  # bounded memory: the distance samples are n x k points
            return np.concatenate([self.moves_blocked(P0[i:i + MOVE_CHUNK], P1[i:i + MOVE_CHUNK], clearance)
                                   for i in range(0, n, MOVE_CHUNK)])
        seg = P1 - P0
        length = np.linalg.norm(seg, axis=1)
        rc = self.raycasting_scene
        # exact early-out: a segment lies inside the ball of radius length / 2 around its middle,
        # so when the nearest surface is farther than that plus the clearance, nothing is near it
        mid = ((P0 + P1) / 2).astype(np.float32)
        near = rc.compute_distance(o3d.core.Tensor(mid)).numpy() < length / 2 + clearance
        if not np.all(near):
            out = np.zeros(n, bool)
            if np.any(near):
                out[near] = self._swept(P0[near], P1[near], clearance)
            return out
        return self._swept(P0, P1, clearance)

    def _swept(self, P0: np.ndarray, P1: np.ndarray, clearance: float) -> np.ndarray:
        import open3d as o3d

        n = len(P0)
        seg = P1 - P0
        length = np.linalg.norm(seg, axis=1)
        rc = self.raycasting_scene
        out = np.zeros(n, bool)
        moving = length > 1e-9
        if np.any(moving):
            d = seg[moving] / length[moving, None]
            rays = np.concatenate([P0[moving], d], axis=1).astype(np.float32)
            t = rc.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
            out[moving] = t <= length[moving] + clearance
        k = int(np.ceil(float(length.max()) / max(clearance / 2.0, 1e-3))) + 1
        s = np.linspace(0.0, 1.0, k)
        pts = (P0[:, None, :] + s[None, :, None] * seg[:, None, :]).reshape(-1, 3).astype(np.float32)
        dist = rc.compute_distance(o3d.core.Tensor(pts)).numpy().reshape(n, k)
        return out | np.any(dist < clearance, axis=1)

    def move_blocked(self, p0, p1, clearance: float) -> bool:
        return bool(self.moves_blocked(np.asarray(p0)[None], np.asarray(p1)[None], clearance)[0])

    def inside(self, P, roofs: bool = False) -> np.ndarray:
        """(N,) bool: is each point inside a closed object (a building's hollow shell is clear of its
        walls but unreachable)? An upward ray from inside crosses the mesh an odd number of times.

        The count is even inside a podium under its tower (the tower stands open on the podium's
        roof); `roofs` also calls a point inside when the first surface straight above it is a closed
        one seen from behind. The benchmark generator counts crossings only (its tasks stay as they
        were; such points have no path out and make no task).
        """
        import open3d as o3d

        pts = np.asarray(P, np.float32).reshape(-1, 3)
        rays = o3d.core.Tensor(np.concatenate([pts, np.tile(np.float32([0.0, 0.0, 1.0]), (len(pts), 1))], axis=1))
        out = self.raycasting_scene.count_intersections(rays, nthreads=1).numpy() % 2 == 1
        if roofs:
            prim = self.raycasting_scene.cast_rays(rays, nthreads=1)["primitive_ids"].numpy().astype(np.int64)
            hit = prim < len(self.triangles)
            t = prim[hit]
            out[np.flatnonzero(hit)[self.closed[t] & (self.tri_attr[t, 12] > 0)]] = True
        return out

    def point_clear(self, P, clearance: float) -> np.ndarray:
        """(N,) bool: is each point farther than `clearance` from every surface?"""
        import open3d as o3d

        pts = np.asarray(P, np.float32).reshape(-1, 3)
        return self.raycasting_scene.compute_distance(o3d.core.Tensor(pts)).numpy() >= clearance

