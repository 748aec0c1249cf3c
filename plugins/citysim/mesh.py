"""One triangle soup for the whole city, with per-triangle attributes the renderer gathers.

Every triangle carries its instance id, its class id, its outward normal and an affine map from
the hit's barycentric coordinates to texture pixels of one atlas tile (repeated for facades,
paving, bays). Keeping this per triangle turns shading into a handful of numpy gathers.

Triangles also say whether they bound a closed volume (`closed`): a camera outside every volume
never sees such a triangle from behind, so a rasteriser may cull its back (see `MeshBuilder.closed`).
"""
from __future__ import annotations

import contextlib

import numpy as np

from avos_plugins.citysim.city import SIDEWALK_Z
from avos_plugins.citysim.textures import Tex

Z = np.array([0.0, 0.0, 1.0])
EPS = 0.02  # texture pixels kept away from a non-repeating tile's edge
MAX_EDGE = 12.0  # metres: longer quads are split (see `quad`)
STANDING_Z = SIDEWALK_Z + 1e-6  # a volume whose base is no higher stands on the ground or a sidewalk: no camera sees under it


def _cross(a, b) -> np.ndarray:
    """np.cross for two 3-vectors without its per-call overhead (the builder calls it 10^5 times)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


class MeshBuilder:
    """Accumulates quads, boxes, prisms and blobs; `arrays()` returns numpy arrays."""

    def __init__(self):
        self.verts: list[np.ndarray] = []
        self.tris: list[np.ndarray] = []
        self.attr: list[np.ndarray] = []   # per triangle: s0 ds1 ds2 t0 dt1 dt2 tx ty tw th nx ny nz
        self.ids: list[np.ndarray] = []    # per triangle: instance, class
        self.shut: list[np.ndarray] = []   # per triangle: bounds a closed volume
        self.n = 0
        self._closed = 0

    @contextlib.contextmanager
    def closed(self):
        """Triangles added inside this block bound a closed volume, outward normals out.

        "Closed" as a camera can tell: the volume may stand open on the ground or on a roof, since no
        pose the simulator allows (above the sidewalks, outside every volume) looks into it from there.
        """
        self._closed += 1
        try:
            yield
        finally:
            self._closed -= 1

    def _closed_if(self, cond: bool):
        return self.closed() if cond else contextlib.nullcontext()

    def _ids(self, inst: int, cls: int, n: int) -> None:
        self.ids.append(np.tile(np.array([[inst, cls]]), (n, 1)))
        self.shut.append(np.full(n, self._closed > 0))

    # --- primitives -------------------------------------------------------------------------

    def quad(self, p0, u, v, tex: Tex, inst: int, cls: int, rep=(1.0, 1.0)) -> None:
        """A rectangle p0, p0+u, p0+u+v, p0+v seen from its front: u points right, v down.

        `rep` repeats the tile (facades, paving); (1, 1) stretches it once over the quad. Quads
        longer than `MAX_EDGE` are split into a grid: long thin triangles spanning a whole street
        make Embree's BVH boxes overlap everything and slow every ray down.
        """
        p0, u, v = (np.asarray(a, float) for a in (p0, u, v))
        normal = _cross(v, u)
        nn = np.linalg.norm(normal)
        if nn < 1e-12:
            return
        normal = normal / nn
        nu = max(1, int(np.ceil(np.linalg.norm(u) / MAX_EDGE)))
        nv = max(1, int(np.ceil(np.linalg.norm(v) / MAX_EDGE)))
        for r_, n_ in zip(rep, (tex.w, tex.h)):
            if abs(r_ - 1.0) > 1e-9 and n_ & (n_ - 1):
                raise ValueError(f"a repeated tile needs power-of-two sides (Atlas.add(..., repeat=True)), got {tex}")
        su, sv = rep[0] * tex.w, rep[1] * tex.h
        if nu == 1 and nv == 1:
            self._quad1(p0, u, v, su, sv, tex, normal, inst, cls)
            return
        gu = np.linspace(0.0, 1.0, nu + 1)
        gv = np.linspace(0.0, 1.0, nv + 1)
        P = p0[None, None, :] + gv[:, None, None] * v[None, None, :] + gu[None, :, None] * u[None, None, :]
        S = np.clip(gu * su, EPS, su - EPS)
        Tt = np.clip(gv * sv, EPS, sv - EPS)
        ii, jj = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
        ii, jj = ii.ravel(), jj.ravel()
        k = len(ii)
        corners = np.stack([P[ii, jj], P[ii, jj + 1], P[ii + 1, jj + 1], P[ii + 1, jj]], axis=1)  # k,4,3
        st = np.stack([np.stack([S[jj], Tt[ii]], 1), np.stack([S[jj + 1], Tt[ii]], 1),
                       np.stack([S[jj + 1], Tt[ii + 1]], 1), np.stack([S[jj], Tt[ii + 1]], 1)], axis=1)  # k,4,2
        base = self.n
        self.verts.append(corners.reshape(-1, 3))
        self.n += 4 * k
        offs = (np.arange(k) * 4)[:, None, None] + np.array([[0, 1, 2], [0, 2, 3]])[None]
        self.tris.append((offs + base).reshape(-1, 3))
        a, b, c = st[:, [0, 0]], st[:, [1, 2]], st[:, [2, 3]]  # per quad, two triangles
        rows = np.concatenate([a[..., 0:1], b[..., 0:1] - a[..., 0:1], c[..., 0:1] - a[..., 0:1],
                               a[..., 1:2], b[..., 1:2] - a[..., 1:2], c[..., 1:2] - a[..., 1:2]], axis=2)
        rows = rows.reshape(-1, 6)
        extra = np.tile(np.array([tex.x, tex.y, tex.w, tex.h, *normal]), (len(rows), 1))
        self.attr.append(np.concatenate([rows, extra], axis=1))
        self._ids(inst, cls, len(rows))

    def _quad1(self, p0, u, v, su, sv, tex: Tex, normal, inst: int, cls: int) -> None:
        base = self.n
        self.verts.append(np.array([p0, p0 + u, p0 + u + v, p0 + v]))
        self.n += 4
        self.tris.append(np.array([[base, base + 1, base + 2], [base, base + 2, base + 3]]))
        s0, s1, t0, t1 = EPS, su - EPS, EPS, sv - EPS
        nx, ny, nz = normal
        # triangle (0, 1, 2): corners (s0,t0) (s1,t0) (s1,t1); triangle (0, 2, 3): (s0,t0) (s1,t1) (s0,t1)
        self.attr.append(np.array([
            [s0, s1 - s0, s1 - s0, t0, 0.0, t1 - t0, tex.x, tex.y, tex.w, tex.h, nx, ny, nz],
            [s0, s1 - s0, 0.0, t0, t1 - t0, t1 - t0, tex.x, tex.y, tex.w, tex.h, nx, ny, nz]]))
        self._ids(inst, cls, 2)

    def face(self, center, normal, right, half_w: float, half_h: float, tex: Tex, inst: int, cls: int,
             rep=(1.0, 1.0)) -> None:
        """A rectangle centred at `center` facing `normal`, `right` being the viewer's right."""
        c, n, r = (np.asarray(a, float) for a in (center, normal, right))
        down = _cross(r, n)  # so that cross(down, right) == normal
        self.quad(c - half_w * r - half_h * down, 2 * half_w * r, 2 * half_h * down, tex, inst, cls, rep)

    def box(self, cx: float, cy: float, z0: float, yaw: float, w: float, d: float, h: float,
            tex, inst: int, cls: int, bottom: bool = False, rep: dict | None = None) -> None:
        """A box on the ground footprint centred (cx, cy), rotated by `yaw` (degrees; front faces yaw).

        `w` is the lateral size, `d` the depth along the facing, `h` the height. `tex` is one Tex
        or a dict with keys front, back, left, right, top, bottom (missing keys use "side" or "all").
        """
        yr = np.radians(yaw)
        f = np.array([np.cos(yr), np.sin(yr), 0.0])
        lat = np.array([-np.sin(yr), np.cos(yr), 0.0])
        c = np.array([cx, cy, z0 + h / 2.0])
        t = tex if isinstance(tex, dict) else {"all": tex}
        rep = rep or {}

        def pick(key: str) -> Tex:
            return t.get(key) or t.get("side" if key in ("back", "left", "right") else "", None) or t["all"]

        with self._closed_if(bottom or z0 <= STANDING_Z):
            self.face(c + f * d / 2, f, lat, w / 2, h / 2, pick("front"), inst, cls, rep.get("front", (1, 1)))
            self.face(c - f * d / 2, -f, -lat, w / 2, h / 2, pick("back"), inst, cls, rep.get("back", (1, 1)))
            self.face(c + lat * w / 2, lat, -f, d / 2, h / 2, pick("left"), inst, cls, rep.get("left", (1, 1)))
            self.face(c - lat * w / 2, -lat, f, d / 2, h / 2, pick("right"), inst, cls, rep.get("right", (1, 1)))
            self.face(c + Z * h / 2, Z, -lat, w / 2, d / 2, pick("top"), inst, cls, rep.get("top", (1, 1)))
            if bottom:
                self.face(c - Z * h / 2, -Z, lat, w / 2, d / 2, pick("bottom"), inst, cls)

    def ground(self, x0: float, y0: float, x1: float, y1: float, z: float, tex: Tex, inst: int, cls: int,
               tile_m: tuple[float, float] | None = None, yaw: float = 0.0) -> None:
        """A horizontal rectangle (texture up = +y, or `yaw` + 90 when given), tiled every `tile_m`."""
        w, h = x1 - x0, y1 - y0
        rep = (1.0, 1.0) if tile_m is None else (w / tile_m[0], h / tile_m[1])
        if yaw % 180 == 0:
            self.quad([x0, y1, z], [w, 0, 0], [0, -h, 0], tex, inst, cls, rep)
        else:  # texture "up" along +x: u runs -y ... +y ... seen from above
            rep = (1.0, 1.0) if tile_m is None else (h / tile_m[0], w / tile_m[1])
            self.quad([x1, y1, z], [0, -h, 0], [-w, 0, 0], tex, inst, cls, rep)

    def prism(self, cx: float, cy: float, z0: float, z1: float, r: float, tex: Tex, inst: int, cls: int,
              sides: int = 8, top: bool = True, r_top: float | None = None) -> None:
        """An n-sided vertical prism (or frustum when `r_top` differs): poles, hydrants, trunks."""
        r_top = r if r_top is None else r_top
        a = np.linspace(0, 2 * np.pi, sides + 1)
        with self._closed_if(top and z0 <= STANDING_Z):
            for i in range(sides):
                p = [np.array([cx + rr * np.cos(a[k]), cy + rr * np.sin(a[k]), zz])
                     for k, rr, zz in ((i, r_top, z1), (i + 1, r_top, z1), (i + 1, r, z0), (i, r, z0))]
                self._poly4(p, tex, inst, cls, outward=np.array([np.cos(a[i] + np.pi / sides), np.sin(a[i] + np.pi / sides), 0]))
            if top:
                self.disc(cx, cy, z1, r_top, tex, inst, cls, sides)

    def disc(self, cx: float, cy: float, z: float, r: float, tex: Tex, inst: int, cls: int, sides: int = 8,
             apex: float = 0.0) -> None:
        """A horizontal n-gon (a cone when `apex` > 0: pavilion roofs, tree tops)."""
        a = np.linspace(0, 2 * np.pi, sides + 1)
        c = np.array([cx, cy, z + apex])
        with self._closed_if(apex > 0):
            for i in range(sides):
                p1 = np.array([cx + r * np.cos(a[i]), cy + r * np.sin(a[i]), z])
                p2 = np.array([cx + r * np.cos(a[i + 1]), cy + r * np.sin(a[i + 1]), z])
                self._tri(c, p1, p2, tex, inst, cls)
            if apex > 0:
                for i in range(sides):  # underside, seen from below
                    p1 = np.array([cx + r * np.cos(a[i]), cy + r * np.sin(a[i]), z])
                    p2 = np.array([cx + r * np.cos(a[i + 1]), cy + r * np.sin(a[i + 1]), z])
                    self._tri(np.array([cx, cy, z]), p2, p1, tex, inst, cls)

    def blob(self, cx: float, cy: float, z0: float, z1: float, r: float, tex: Tex, inst: int, cls: int,
             sides: int = 6, rng: np.random.Generator | None = None) -> None:
        """A rounded crown: rings of a lathe profile, slightly jittered."""
        with self.closed():
            prof = np.array([[0.0, 0.3], [0.3, 0.95], [0.7, 0.85], [1.0, 0.2]])
            a = np.linspace(0, 2 * np.pi, sides + 1) + (rng.uniform(0, 1) if rng is not None else 0.0)
            rings = []
            for t, s in prof:
                rr = r * s * (1 + (rng.uniform(-0.12, 0.12, sides + 1) if rng is not None else 0.0))
                rr[-1] = rr[0]
                rings.append(np.stack([cx + rr * np.cos(a), cy + rr * np.sin(a), np.full(sides + 1, z0 + t * (z1 - z0))], 1))
            for k in range(len(rings) - 1):
                lo, hi = rings[k], rings[k + 1]
                for i in range(sides):
                    mid = (a[i] + a[i + 1]) / 2
                    self._poly4([hi[i], hi[i + 1], lo[i + 1], lo[i]], tex, inst, cls,
                                outward=np.array([np.cos(mid), np.sin(mid), 0.4 * (k - 1.0)]))
            top = rings[-1]
            for i in range(sides):
                self._tri(np.array([cx, cy, z1 + 0.1 * (z1 - z0)]), top[i], top[i + 1], tex, inst, cls)
            bot = rings[0]
            for i in range(sides):
                self._tri(np.array([cx, cy, z0]), bot[i + 1], bot[i], tex, inst, cls)

    # --- low level ----------------------------------------------------------------------------

    def _poly4(self, p, tex: Tex, inst: int, cls: int, outward: np.ndarray) -> None:
        """Quad from 4 corner points (top-left, top-right, bottom-right, bottom-left), any shape."""
        p = [np.asarray(q, float) for q in p]
        n = _cross(p[3] - p[0], p[1] - p[0])
        if np.linalg.norm(n) < 1e-12:
            n = _cross(p[2] - p[1], p[0] - p[1])
        if np.dot(n, outward) < 0:
            n = -n
        n = _unit(n)
        base = self.n
        self.verts.append(np.stack(p))
        self.n += 4
        st = np.array([[EPS, EPS], [tex.w - EPS, EPS], [tex.w - EPS, tex.h - EPS], [EPS, tex.h - EPS]])
        tri = np.array([[0, 1, 2], [0, 2, 3]])
        self.tris.append(tri + base)
        rows = [[st[a, 0], st[b, 0] - st[a, 0], st[c, 0] - st[a, 0], st[a, 1], st[b, 1] - st[a, 1],
                 st[c, 1] - st[a, 1], tex.x, tex.y, tex.w, tex.h, *n] for a, b, c in tri]
        self.attr.append(np.array(rows))
        self._ids(inst, cls, 2)

    def _tri(self, a, b, c, tex: Tex, inst: int, cls: int) -> None:
        a, b, c = (np.asarray(q, float) for q in (a, b, c))
        n = _cross(b - a, c - a)
        nn = np.linalg.norm(n)
        if nn < 1e-12:
            return
        n = n / nn
        base = self.n
        self.verts.append(np.stack([a, b, c]))
        self.n += 3
        self.tris.append(np.array([[0, 1, 2]]) + base)
        cx, cy = tex.w / 2, tex.h / 2
        self.attr.append(np.array([[cx, 0, 0, cy, 0, 0, tex.x, tex.y, tex.w, tex.h, *n]]))
        self._ids(inst, cls, 1)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """vertices (V,3) float32, triangles (T,3) uint32, attributes (T,13) float32, ids (T,2) int32, closed (T,) bool."""
        return (np.concatenate(self.verts).astype(np.float32), np.concatenate(self.tris).astype(np.uint32),
                np.concatenate(self.attr).astype(np.float32), np.concatenate(self.ids).astype(np.int32),
                np.concatenate(self.shut))
