"""Procedural cities: `build_city(scene_id, seed)` -> `City` (deterministic, cached per process).

A city is a road grid over the scene bounds plus a margin. Each block is one of: a building
block (buildings along its edges facing the streets, shops with named signboards on the ground
floors, blade and flat signs, wall billboards, a courtyard parking lot or lawn), a parking block
(rows of marked bays with vehicles, lawn strips, cabinets, a garbage station) or a park (lawn,
trees, paths, pavilions, benches, railings, billboards). Sidewalks carry street furniture.
Every object is a `CityObject` with an instance id and a class of `VOCABULARY`; all geometry is
one triangle soup (see `plugins.citysim.mesh`) that the renderer and the move checks share.
"""
from __future__ import annotations

import hashlib
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from avos_core.types import SceneInfo
from plugins.citysim import textures as T
from plugins.citysim.mesh import MeshBuilder
from plugins.citysim.scenes import SceneSpec, scene_spec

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
# Classes worth naming as context ("near the parking lot") in `attrs["near"]`.
NOTABLE = ("parking lot", "lawn", "building", "shop", "billboard", "bus station", "garbage station",
           "vending machine", "fire hydrant", "bench", "pavilion", "cabinet", "tree", "car", "police car",
           "truck", "jeep", "railing", "sign", "poster")
GROUND_Z = -0.03  # height of the open fields around the generated area (an analytic plane)
COMPASS = ("east", "north-east", "north", "north-west", "west", "south-west", "south", "south-east")  # ENU yaw / 45
MOVE_CHUNK = 20000  # segments per batch in City.moves_blocked
NEAR_M = 8.0  # footprint gap below which two objects are "near" each other

SHOP_TYPES = {
    "coffee shop": ["Cafe", "Coffee", "Espresso Bar"], "bakery": ["Bakery", "Bread House"],
    "pharmacy": ["Pharmacy", "Drugstore"], "bookstore": ["Books", "Book House"], "bank": ["Bank"],
    "restaurant": ["Restaurant", "Kitchen", "Noodles", "Grill"], "convenience store": ["Mart", "Market"],
    "currency exchange": ["Exchange"], "jewelry store": ["Jewelry"], "phone shop": ["Mobile", "Telecom"],
    "flower shop": ["Flowers"], "hair salon": ["Hair Salon"], "fruit shop": ["Fruits"], "hotel": ["Hotel"],
    "pet shop": ["Pet Shop"], "tea house": ["Tea House"], "clinic": ["Clinic", "Dental"], "gym": ["Fitness"],
}
NAME_WORDS = ["Central", "Golden", "Sunny", "Blue Sky", "Red Lantern", "Green Leaf", "Lucky", "Star", "Harbor",
              "Pearl", "Metro", "Happy", "Royal", "Silver", "Orchid", "Maple", "Panda", "Dragon", "Lotus", "Ocean",
              "Phoenix", "Crystal", "Jade", "Sunrise", "Hua Xia", "Liberty", "Oasis", "Union", "Rainbow", "Tiger",
              "Bamboo", "Empire", "Willow", "Coral", "Summit", "Aurora"]
CHAINS = [("Family Mart", "convenience store"), ("City Bank", "bank"), ("Daily Coffee", "coffee shop")]
POSTER_TITLES = [("CAR TRADING", "used cars"), ("PIPELINE REPAIR", "24 h service"), ("WATER DELIVERY", "fresh water"),
                 ("HOME REPAIR", "call us"), ("SUMMER SALE", "up to 50% off"), ("NEW PHONE", "now in store"),
                 ("CONCERT", "saturday night"), ("GYM OPEN", "join today"), ("FRESH JUICE", "100% fruit"),
                 ("TRAVEL", "fly to the sea"), ("MOVIE NIGHT", "cinema city"), ("BOOK FAIR", "city library"),
                 ("ENGLISH CLASS", "start now"), ("PIZZA", "hot and fast"), ("LOANS", "low rates")]
BILLBOARD_TITLES = [("DRINK COLA", "ice cold"), ("SMART TV", "see more"), ("SUPER SUV", "drive big"),
                    ("SKY AIR", "fly with us"), ("REAL ESTATE", "your new home"), ("FAST FOOD", "open 24 h"),
                    ("CITY BANK", "save today"), ("SPORTS SHOES", "run faster"), ("HOLIDAY", "beach resort"),
                    ("GREEN ENERGY", "clean power")]
BLADE_WORDS = ["HOTEL", "KTV", "BAR", "SPA", "CAFE", "BANK", "CLINIC", "TEA", "GYM", "SALON", "BOOKS", "SPORT"]
TOWER_NAMES = ["Customs Building", "Trade Center", "Tower", "Plaza", "Mansion", "Office Park", "Hospital",
               "Science Hall", "Post Office", "Library"]
WALLS = [("white", (226, 224, 216)), ("beige", (214, 196, 160)), ("grey", (150, 150, 152)),
         ("brown", (140, 96, 70)), ("light blue", (150, 182, 206)), ("red", (170, 76, 60)),
         ("yellow", (214, 186, 110)), ("silver", (184, 188, 194)), ("pink", (210, 160, 160))]
GLASS = [(60, 86, 110), (70, 110, 130), (40, 60, 80), (90, 120, 140)]
CAR_COLORS = ["white", "black", "red", "blue", "silver", "yellow", "pink", "green", "grey", "orange"]
JEEP_COLORS = ["yellow", "green", "black", "white", "dark green", "red"]
SIGN_COLORS = ["red", "blue", "green", "yellow", "white", "orange", "purple", "black"]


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
    """A generated city: objects, one triangle mesh with per-triangle attributes, the texture atlas."""

    vocabulary: tuple[str, ...] = VOCABULARY

    def __init__(self, spec: SceneSpec, seed: int, objects: list[CityObject], vertices: np.ndarray,
                 triangles: np.ndarray, tri_attr: np.ndarray, tri_ids: np.ndarray, atlas: np.ndarray):
        self.spec, self.seed = spec, int(seed)
        self.scene: SceneInfo = spec.info()
        self.objects = objects
        self._by_id = {o.id: o for o in objects}
        self.vertices, self.triangles = vertices, triangles
        self.tri_attr, self.tri_ids = tri_attr, tri_ids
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

    def point_clear(self, P, clearance: float) -> np.ndarray:
        """(N,) bool: is each point farther than `clearance` from every surface?"""
        import open3d as o3d

        pts = np.asarray(P, np.float32).reshape(-1, 3)
        return self.raycasting_scene.compute_distance(o3d.core.Tensor(pts)).numpy() >= clearance


# --------------------------------------------------------------------------------------------

def _rng_for(scene_id: str, seed: int) -> np.random.Generator:
    digest = hashlib.sha256(f"citysim:{scene_id}:{int(seed)}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


class CityBuilder:
    """The generator's state: rng, mesh, atlas, objects and the footprints already taken.

    `generate()` lays out the procedural city; tests and hand-made scenes can instead add
    objects with `new()` and geometry with `mb` (a `MeshBuilder`), then call `finish()`.
    """

    SIDEWALK_Z = 0.15

    def __init__(self, spec: SceneSpec, seed: int):
        self.spec, self.rng = spec, _rng_for(spec.scene_id, seed)
        self.mb = MeshBuilder()
        self.atlas = T.Atlas()
        self.objects: list[CityObject] = []
        self.taken: list[tuple[float, float, float, float]] = []
        s = spec
        self.ext = (-s.x_half - s.margin, -s.y_half - s.margin, s.x_half + s.margin, s.y_half + s.margin)
        self.outskirts = 0
        self.shop_names: list[str] = []
        self._tex_cache: dict = {}
        r = self.rng
        a = self.atlas
        self.tex = {
            "paving": a.add(T.paving(r), repeat=True), "plaza": a.add(T.paving(r, (196, 186, 170)), repeat=True), "kerb": a.solid((150, 150, 146)),
            "grass": a.add(T.grass(r), repeat=True), "bay": a.add(T.parking_bay(r), repeat=True), "lot": a.add(T.asphalt(r, 16, 16), repeat=True),
            "asphalt": a.add(T.asphalt(r, 16, 16), repeat=True), "crossing": a.add(T.crossing_tile(r), repeat=True), "roof": a.add(T.roof(r), repeat=True),
            "leaves": [a.add(T.leaves(r, c)) for c in ((56, 110, 46), (72, 128, 52), (44, 92, 50), (96, 130, 60))],
            "bark": a.add(T.bark(r)), "metal": a.solid((90, 92, 96)), "dark": a.solid((28, 28, 30)),
            "glass": a.solid((60, 80, 92)), "white": a.solid(T.COLORS["white"]), "light": a.solid((250, 240, 200)),
        }
        self.road_tex = {w: a.add(T.road_tile(r, w), repeat=True) for w in (10.0, 14.0)}

    # --- bookkeeping ---------------------------------------------------------------------

    def new(self, cls: str, name: Optional[str] = None, color: Optional[str] = None, **attrs: Any) -> int:
        oid = len(self.objects) + 1
        self.objects.append(CityObject(oid, cls, name, color, attrs=dict(attrs)))
        return oid

    def free(self, x0: float, y0: float, x1: float, y1: float) -> bool:
        for a0, b0, a1, b1 in self.taken:
            if x0 < a1 and a0 < x1 and y0 < b1 and b0 < y1:
                return False
        return True

    def take(self, x0: float, y0: float, x1: float, y1: float) -> None:
        self.taken.append((min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)))

    def try_take(self, cx: float, cy: float, hx: float, hy: float) -> bool:
        box = (cx - hx, cy - hy, cx + hx, cy + hy)
        if self.free(*box):
            self.take(*box)
            return True
        return False

    def shop_name(self) -> tuple[str, str]:
        r = self.rng
        if r.random() < 0.12:
            return CHAINS[int(r.integers(len(CHAINS)))]
        for _ in range(20):
            kind = list(SHOP_TYPES)[int(r.integers(len(SHOP_TYPES)))]
            word = NAME_WORDS[int(r.integers(len(NAME_WORDS)))]
            suffix = SHOP_TYPES[kind][int(r.integers(len(SHOP_TYPES[kind])))]
            name = f"{word} {suffix}"
            if name not in self.shop_names:
                self.shop_names.append(name)
                return name, kind
        return name, kind

    def cached(self, key, draw) -> "T.Tex":
        """An atlas tile shared by every object with the same look (vehicle paint, storefronts)."""
        if key not in self._tex_cache:
            self._tex_cache[key] = self.atlas.add(draw())
        return self._tex_cache[key]

    def pick(self, seq):
        return seq[int(self.rng.integers(len(seq)))]

    # --- the city --------------------------------------------------------------------------

    def generate(self) -> None:
        s, r = self.spec, self.rng
        X0, X1 = -s.x_half - s.margin, s.x_half + s.margin
        Y0, Y1 = -s.y_half - s.margin, s.y_half + s.margin
        self.ext = (X0, Y0, X1, Y1)
        xs = self._road_lines(X0, X1)
        ys = self._road_lines(Y0, Y1)
        self.rw_x = {x: (14.0 if r.random() < 0.3 else 10.0) for x in xs}
        self.rw_y = {y: (14.0 if r.random() < 0.3 else 10.0) for y in ys}
        # the fields around the city are the renderer's analytic plane z = GROUND_Z (no triangles):
        # one huge quad would overlap every BVH node and slow down every ray
        self.outskirts = self.new("lawn", name="outskirts", color="green", outskirts=True)
        self._roads(xs, ys)
        bx = [X0] + xs + [X1]
        by = [Y0] + ys + [Y1]
        blocks = []
        for i in range(len(bx) - 1):
            for j in range(len(by) - 1):
                x0 = bx[i] + (self.rw_x[bx[i]] / 2 if bx[i] in self.rw_x else 0)
                x1 = bx[i + 1] - (self.rw_x[bx[i + 1]] / 2 if bx[i + 1] in self.rw_x else 0)
                y0 = by[j] + (self.rw_y[by[j]] / 2 if by[j] in self.rw_y else 0)
                y1 = by[j + 1] - (self.rw_y[by[j + 1]] / 2 if by[j + 1] in self.rw_y else 0)
                if x1 - x0 > 12 and y1 - y0 > 12:
                    blocks.append((x0, y0, x1, y1))
        kinds = self._block_kinds(blocks)
        for b, k in zip(blocks, kinds):
            self._block(b, k)
        self._roadside_vehicles(xs, ys)

    def _road_lines(self, lo: float, hi: float) -> list[float]:
        s, r = self.spec, self.rng
        first = float(r.uniform(-0.3, 0.3) * s.block[0])
        out = [first]
        x = first
        while True:
            x += float(r.uniform(*s.block))
            if x > hi - 15:
                break
            out.append(x)
        x = first
        while True:
            x -= float(r.uniform(*s.block))
            if x < lo + 15:
                break
            out.insert(0, x)
        return [round(v, 2) for v in out]

    def _block_kinds(self, blocks) -> list[str]:
        """Kinds by the spec's weights, with at least one parking and one park block when allowed."""
        s, r = self.spec, self.rng
        names = ("buildings", "parking", "park")
        w = np.asarray(s.kinds, float) / sum(s.kinds)
        kinds = [names[int(r.choice(3, p=w))] for _ in blocks]
        inside = [i for i, (x0, y0, x1, y1) in enumerate(blocks)
                  if x1 > -s.x_half and x0 < s.x_half and y1 > -s.y_half and y0 < s.y_half]
        order = [inside[int(k)] for k in r.permutation(len(inside))]
        for kind, weight in zip(("parking", "park"), w[1:]):
            if weight > 0 and not any(kinds[i] == kind for i in inside) and len(order) > 2:
                kinds[order.pop()] = kind
        return kinds

    # --- roads -----------------------------------------------------------------------------

    def _roads(self, xs: list[float], ys: list[float]) -> None:
        X0, Y0, X1, Y1 = self.ext
        mb, tex = self.mb, self.tex
        cross_y = [Y0] + ys + [Y1]
        for x in xs:
            w = self.rw_x[x]
            for a, b in zip(cross_y[:-1], cross_y[1:]):
                a2 = a + (self.rw_y[a] / 2 if a in self.rw_y else 0)
                b2 = b - (self.rw_y[b] / 2 if b in self.rw_y else 0)
                rid = self.new("road", name=None, color="grey", axis="north-south")
                mb.ground(x - w / 2, a2, x + w / 2, b2, 0.0, self.road_tex[w], rid, CLS["road"], (w, 8.0))
                for yy, sgn in ((a2, 1), (b2, -1)):
                    if yy in (Y0, Y1):
                        continue
                    y_lo, y_hi = sorted((yy, yy + sgn * 3.0))
                    mb.ground(x - w / 2 + 0.5, y_lo, x + w / 2 - 0.5, y_hi, 0.01, tex["crossing"], rid, CLS["road"], (1.0, 3.0))
        cross_x = [X0] + xs + [X1]
        for y in ys:
            w = self.rw_y[y]
            for a, b in zip(cross_x[:-1], cross_x[1:]):
                a2 = a + (self.rw_x[a] / 2 if a in self.rw_x else 0)
                b2 = b - (self.rw_x[b] / 2 if b in self.rw_x else 0)
                rid = self.new("road", name=None, color="grey", axis="east-west")
                mb.ground(a2, y - w / 2, b2, y + w / 2, 0.0, self.road_tex[w], rid, CLS["road"], (w, 8.0), yaw=90)
                for xx, sgn in ((a2, 1), (b2, -1)):
                    if xx in (X0, X1):
                        continue
                    x_lo, x_hi = sorted((xx, xx + sgn * 3.0))
                    mb.ground(x_lo, y - w / 2 + 0.5, x_hi, y + w / 2 - 0.5, 0.01, tex["crossing"], rid, CLS["road"],
                              (1.0, 3.0), yaw=90)
        for x in xs:
            for y in ys:
                rid = self.new("road", color="grey", axis="crossing")
                wx, wy = self.rw_x[x], self.rw_y[y]
                mb.ground(x - wx / 2, y - wy / 2, x + wx / 2, y + wy / 2, 0.0, tex["asphalt"], rid, CLS["road"], (4.0, 4.0))

    # --- blocks ----------------------------------------------------------------------------

    def _block(self, b, kind: str) -> None:
        x0, y0, x1, y1 = b
        mb, tex, z = self.mb, self.tex, self.SIDEWALK_Z
        sid = self.new("sidewalk", color="grey")
        mb.box((x0 + x1) / 2, (y0 + y1) / 2, 0.0, 0.0, y1 - y0, x1 - x0, z,
               {"top": tex["paving"], "all": tex["kerb"]}, sid, CLS["sidewalk"],
               rep={"top": ((y1 - y0) / 2.0, (x1 - x0) / 2.0)})
        sw = 3.5
        inner = (x0 + sw, y0 + sw, x1 - sw, y1 - sw)
        self._street_furniture(b, kind)
        if kind == "buildings":
            self._building_block(inner)
        elif kind == "parking":
            self._parking_block(inner)
        else:
            self._park_block(inner)

    def _building_block(self, inner) -> None:
        r = self.rng
        x0, y0, x1, y1 = inner
        W, H = x1 - x0, y1 - y0
        d = float(min(r.uniform(12, 20), W / 2.4, H / 2.4))
        if d < 6:
            self._building((x0, y0, x1, y1), -90.0)
            return
        # south and north strips span the block's width, west and east strips the rest
        strips = [((x0, y0, x1, y0 + d), -90.0, "x"), ((x0, y1 - d, x1, y1), 90.0, "x"),
                  ((x0, y0 + d, x0 + d, y1 - d), 180.0, "y"), ((x1 - d, y0 + d, x1, y1 - d), 0.0, "y")]
        for (sx0, sy0, sx1, sy1), yaw, axis in strips:
            lo, hi = (sx0, sx1) if axis == "x" else (sy0, sy1)
            p = lo
            while hi - p > 8:
                w = float(r.uniform(12, 28))
                if hi - (p + w) < 10:
                    w = hi - p
                gap = float(r.uniform(0.5, 2.5))
                a, b = p, p + w - gap
                if b - a > 6:
                    lot = (a, sy0, b, sy1) if axis == "x" else (sx0, a, sx1, b)
                    self._building(lot, yaw)
                p += w
        cx0, cy0, cx1, cy1 = x0 + d + 2, y0 + d + 2, x1 - d - 2, y1 - d - 2
        if cx1 - cx0 > 14 and cy1 - cy0 > 14:
            if r.random() < 0.6:
                self._parking_lot((cx0, cy0, cx1, cy1))
            else:
                if r.random() < 0.5:
                    self._garbage_station(cx0 + 3.0, cy0 + 2.0, 90.0)
                if r.random() < 0.8 and self.try_take((cx0 + cx1) / 2, (cy0 + cy1) / 2, 3.0, 3.0):
                    self._pavilion((cx0 + cx1) / 2, (cy0 + cy1) / 2, self.SIDEWALK_Z + 0.02)
                self._lawn_area((cx0, cy0, cx1, cy1), trees=True)

    # --- buildings ---------------------------------------------------------------------------

    def _building(self, lot, yaw: float) -> None:
        """A building filling `lot` (x0, y0, x1, y1) with its front facing `yaw` (a multiple of 90)."""
        r, mb, tex = self.rng, self.mb, self.tex
        x0, y0, x1, y1 = lot
        z0 = self.SIDEWALK_Z
        front_axis_x = yaw in (90.0, -90.0)  # the facade runs along x
        frontage = (x1 - x0) if front_axis_x else (y1 - y0)
        depth_avail = (y1 - y0) if front_axis_x else (x1 - x0)
        depth = float(max(6.0, depth_avail - r.uniform(0, 3)))
        f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0]).round(6)
        # keep the front flush with the lot's street side, shrink from the back
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        shift = (depth_avail - depth) / 2
        cx, cy = cx + f[0] * shift, cy + f[1] * shift
        floors = int(r.integers(self.spec.floors[0], self.spec.floors[1] + 1))
        height = 4.5 + 3.5 * (floors - 1)
        wall_name, wall = WALLS[int(r.integers(len(WALLS)))]
        glass = GLASS[int(r.integers(len(GLASS)))]
        kind = int(r.integers(3))
        up = self.atlas.add(T.facade_tile(r, wall, glass, kind=kind), repeat=True)
        ground_tex = self.atlas.add(T.ground_wall_tile(r, wall), repeat=True)
        commercial = r.random() < 0.75
        named = floors >= 5 and r.random() < 0.35
        name = None
        if named:
            name = f"{self.pick(NAME_WORDS)} {self.pick(TOWER_NAMES)}"
        bid = self.new("building", name=name, color=wall_name, floors=floors, height=round(height, 1),
                       facing=yaw, commercial=commercial)
        self.take(cx - (frontage if front_axis_x else depth) / 2, cy - (depth if front_axis_x else frontage) / 2,
                  cx + (frontage if front_axis_x else depth) / 2, cy + (depth if front_axis_x else frontage) / 2)
        lat = np.array([-f[1], f[0], 0.0])
        c = np.array([cx, cy, 0.0])
        rim = self.atlas.solid(tuple(int(v * 0.8) for v in wall))

        def volume(cc, fr: float, dp: float, zb: float, h: float, ground: bool) -> None:
            """Walls (a ground-floor band when `ground`), roof and parapet of one box of the building."""
            sides = [(f, lat, fr, dp), (-f, -lat, fr, dp), (lat, -f, dp, fr), (-lat, f, dp, fr)]
            for n, right, width, dist in sides:
                fc = cc + n * dist / 2
                gh = 4.5 if ground else 0.0
                if ground:
                    mb.face(fc + np.array([0, 0, zb + gh / 2]), n, right, width / 2, gh / 2, ground_tex, bid,
                            CLS["building"], (width / 3.0, 1.0))
                uh = h - gh
                if uh > 0:
                    mb.face(fc + np.array([0, 0, zb + gh + uh / 2]), n, right, width / 2, uh / 2, up, bid,
                            CLS["building"], (width / 3.0, uh / 3.5))
            mb.face(cc + np.array([0, 0, zb + h]), np.array([0, 0, 1.0]), -lat, fr / 2, dp / 2, tex["roof"], bid,
                    CLS["building"], (fr / 4.0, dp / 4.0))
            # a parapet rim makes roofs read as roofs from above
            for n, right, width, dist in sides:
                pc = cc + n * (dist / 2 - 0.15)
                mb.box(pc[0], pc[1], zb + h, math.degrees(math.atan2(n[1], n[0])), width, 0.3, 0.6, rim, bid,
                       CLS["building"])

        # tall buildings on wide lots: a two-floor podium (the shops) with a set-back tower on it
        tower = floors >= 6 and frontage > 14 and depth > 12 and r.random() < 0.45
        if tower:
            podium_h = 8.0
            sf, ss, sb = float(r.uniform(2, 4)), float(r.uniform(1.5, 3)), float(r.uniform(0, 2))
            volume(c, frontage, depth, z0, podium_h, True)
            c_top = c - f * (sf - sb) / 2
            fr_top, dp_top = frontage - 2 * ss, depth - sf - sb
            volume(c_top, fr_top, dp_top, z0 + podium_h, height - podium_h, False)
            self.objects[bid - 1].attrs["podium"] = True
        else:
            volume(c, frontage, depth, z0, height, True)
            c_top, fr_top, dp_top = c, frontage, depth
        top = z0 + height
        for _ in range(int(r.integers(0, 4))):  # rooftop plant
            ox, oy = r.uniform(-0.3, 0.3) * fr_top, r.uniform(-0.3, 0.3) * dp_top
            p = c_top + lat * ox + f * oy
            mb.box(p[0], p[1], top, yaw, float(r.uniform(1.5, 3)), float(r.uniform(1.5, 3)), float(r.uniform(1, 2)),
                   tex["metal"], bid, CLS["building"])
        top_front = c_top + f * dp_top / 2
        front_c = c + f * depth / 2
        if commercial:
            self._shops(bid, front_c, f, lat, frontage, yaw)
        else:
            self._wall_extras(bid, front_c, f, lat, frontage, yaw)
        if named and name:
            sw = min(fr_top * 0.7, 2.0 + 0.7 * len(name))
            bg = self.pick(["white", "blue", "red", "black"])
            fg = (250, 250, 250) if bg != "white" else (30, 40, 120)
            img = T.signboard(name.upper(), T.color(bg), fg, sw, 1.6, px_per_m=40, logo=False)
            sid = self.new("sign", name=name, color=bg, orientation="flat", mount="wall", parent=bid, facing=yaw)
            p = top_front + f * 0.15
            mb.box(p[0], p[1], top - 2.2, yaw, sw, 0.3, 1.6, {"front": self.atlas.add(img), "all": self.atlas.solid(T.color(bg))},
                   sid, CLS["sign"], bottom=True)
        if floors >= 4 and r.random() < 0.25:
            # on the street facade above the shops: neighbours hide side walls
            n = f
            pc = top_front + n * 0.2 + lat * float(r.uniform(-0.2, 0.2) * fr_top)
            title, sub = self.pick(BILLBOARD_TITLES)
            bw, bh = min(fr_top * 0.6, 10.0), min(5.0, (height - (8.0 if tower else 0.0) - 6) * 0.6)
            if bh > 2:
                img = T.poster_art(r, title, sub, bw, bh, px_per_m=24)
                oid = self.new("billboard", name=title, color=None, mount="wall", parent=bid,
                               facing=float(math.degrees(math.atan2(n[1], n[0]))), text=f"{title} {sub}")
                mb.box(pc[0], pc[1], z0 + height - bh - 1.5, math.degrees(math.atan2(n[1], n[0])), bw, 0.3, bh,
                       {"front": self.atlas.add(img), "all": tex["metal"]}, oid, CLS["billboard"], bottom=True)
        if r.random() < 0.12:
            title, sub = self.pick(BILLBOARD_TITLES)
            img = T.poster_art(r, title, sub, 8, 3.5, px_per_m=24)
            oid = self.new("billboard", name=title, mount="roof", parent=bid, facing=yaw, text=f"{title} {sub}")
            p = top_front - f * 1.5
            mb.box(p[0], p[1], top + 1.2, yaw, min(8.0, fr_top * 0.8), 0.3, 3.5,
                   {"front": self.atlas.add(img), "all": tex["metal"]}, oid, CLS["billboard"], bottom=True)
            for s_ in (-1, 1):
                q = p + lat * s_ * min(3.0, fr_top * 0.3)
                mb.prism(q[0], q[1], top, top + 1.2, 0.12, tex["metal"], oid, CLS["billboard"], sides=4)

    def _shops(self, bid: int, front_c, f, lat, frontage: float, yaw: float) -> None:
        r, mb, z0 = self.rng, self.mb, self.SIDEWALK_Z
        n = max(1, int(round(frontage / r.uniform(6, 10))))
        unit = frontage / n
        shop_ids = []
        for i in range(n):
            off = -frontage / 2 + unit * (i + 0.5)
            p = front_c + lat * off
            name, kind = self.shop_name()
            bg_name = self.pick(SIGN_COLORS)
            bg = T.color(bg_name)
            fg = (250, 250, 250) if bg_name not in ("white", "yellow") else (30, 30, 30)
            if bg_name == "white":
                fg = tuple(T.color(self.pick(["red", "blue", "green", "black"])))
            front = self.cached(("storefront", bg_name, int(r.integers(3))),
                                lambda: T.storefront(r, 7.6, 3.2, tuple(int(v) for v in (np.asarray(bg) * 0.6 + 40))))
            sid = self.new("shop", name=name, color=bg_name, shop_type=kind, building=bid, facing=yaw)
            q = p + f * 0.06
            mb.face(q + np.array([0, 0, z0 + 0.2 + 1.6]), f, lat, (unit - 0.4) / 2, 1.6, front, sid, CLS["shop"])
            bw, bh = unit * 0.86, 0.95
            img = T.signboard(name.upper(), bg, fg, bw, bh, px_per_m=44)
            gid = self.new("signboard", name=name, color=bg_name, orientation="flat", mount="wall", shop=sid,
                           building=bid, facing=yaw, text_color=None)
            self.objects[sid - 1].attrs["signboard"] = gid
            q = p + f * 0.2
            mb.box(q[0], q[1], z0 + 3.45, yaw, bw, 0.4, bh, {"front": self.atlas.add(img), "all": self.atlas.solid(bg)},
                   gid, CLS["signboard"], bottom=True)
            shop_ids.append(sid)
        self.objects[bid - 1].attrs["shops"] = shop_ids
        # blade signs stick out perpendicular to the facade, between shop fronts
        if r.random() < 0.45:
            for _ in range(int(r.integers(1, 3))):
                k = int(r.integers(0, n + 1))
                off = float(np.clip(-frontage / 2 + unit * k, -frontage / 2 + 0.6, frontage / 2 - 0.6))
                height = self.objects[bid - 1].attrs["height"]
                if height < 9:
                    break
                word = self.pick(BLADE_WORDS)
                bg_name = self.pick(SIGN_COLORS)
                fg = (250, 250, 250) if bg_name not in ("white", "yellow") else (200, 30, 30)
                img = self.atlas.add(T.blade_sign(word, T.color(bg_name), fg, 0.9, 3.0))
                p = front_c + lat * off + f * 0.6
                oid = self.new("sign", name=word, color=bg_name, orientation="perpendicular", mount="wall",
                               parent=bid, facing=yaw)
                mb.box(p[0], p[1], z0 + 5.0, yaw + 90.0, 0.9, 0.16, 3.0,
                       {"front": img, "back": img, "all": self.atlas.solid(T.color(bg_name))}, oid, CLS["sign"],
                       bottom=True)

    def _wall_extras(self, bid: int, front_c, f, lat, frontage: float, yaw: float) -> None:
        r, mb, z0 = self.rng, self.mb, self.SIDEWALK_Z
        if r.random() < 0.6:
            title, sub = self.pick(POSTER_TITLES)
            img = self.atlas.add(T.poster_art(r, title, sub, 1.4, 2.0))
            off = float(r.uniform(-0.3, 0.3) * frontage)
            p = front_c + lat * off + f * 0.04
            oid = self.new("poster", name=title, mount="wall", parent=bid, facing=yaw, text=f"{title} {sub}")
            mb.box(p[0], p[1], z0 + 1.0, yaw, 1.4, 0.06, 2.0, {"front": img, "all": self.atlas.solid((240, 240, 240))},
                   oid, CLS["poster"])
        if r.random() < 0.4:
            word = self.pick([["EXIT"], ["PARKING"], ["NO", "PARKING"], ["OFFICE"], ["ENTRANCE"]])
            bg_name = self.pick(["blue", "green", "red", "white"])
            fg = (250, 250, 250) if bg_name != "white" else (30, 30, 30)
            img = self.atlas.add(T.text_sign(word, T.color(bg_name), fg, 1.6, 0.8))
            off = float(np.clip(r.uniform(-0.45, 0.45) * frontage, -frontage / 2 + 1, frontage / 2 - 1))
            p = front_c + lat * off + f * 0.05
            oid = self.new("sign", name=" ".join(word), color=bg_name, orientation="flat", mount="wall",
                           parent=bid, facing=yaw)
            mb.box(p[0], p[1], z0 + 2.6, yaw, 1.6, 0.08, 0.8, {"front": img, "all": self.atlas.solid(T.color(bg_name))},
                   oid, CLS["sign"], bottom=True)

    # --- parking -----------------------------------------------------------------------------

    def _parking_block(self, inner) -> None:
        r = self.rng
        x0, y0, x1, y1 = inner
        # a lawn strip with trees on one side ("the lawn parking lot"), the lot on the rest
        if (x1 - x0) > (y1 - y0):
            split = x0 + float(r.uniform(6, 9))
            if r.random() < 0.8:
                self._garbage_station((x0 + split) / 2, y1 - 3.0, 0.0)
            if r.random() < 0.5 and self.try_take((x0 + split) / 2, y0 + 4.0, 3.0, 3.0):
                self._pavilion((x0 + split) / 2, y0 + 4.0, self.SIDEWALK_Z + 0.02)
            self._lawn_area((x0, y0, split, y1), trees=True)
            lot = (split + 1, y0, x1, y1)
        else:
            split = y0 + float(r.uniform(6, 9))
            if r.random() < 0.8:
                self._garbage_station(x1 - 3.0, (y0 + split) / 2, 90.0)
            if r.random() < 0.5 and self.try_take(x0 + 4.0, (y0 + split) / 2, 3.0, 3.0):
                self._pavilion(x0 + 4.0, (y0 + split) / 2, self.SIDEWALK_Z + 0.02)
            self._lawn_area((x0, y0, x1, split), trees=True)
            lot = (x0, split + 1, x1, y1)
        self._parking_lot(lot, lawn=True)
        lx0, ly0, lx1, ly1 = lot
        for _ in range(int(r.integers(1, 3))):
            if ly0 > y0 + 1:  # "the white box beside the lawn parking lot": on the lawn strip's edge
                self._cabinet(float(r.uniform(lx0 + 1, lx1 - 1)), ly0 - 0.6, 90.0)
            else:
                self._cabinet(lx0 - 0.6, float(r.uniform(ly0 + 1, ly1 - 1)), 0.0)

    def _parking_lot(self, rect, lawn: bool = False) -> int:
        r, mb, tex = self.rng, self.mb, self.tex
        x0, y0, x1, y1 = rect
        z = self.SIDEWALK_Z + 0.01
        lid = self.new("parking lot", color="grey", lawn=lawn)
        mb.ground(x0, y0, x1, y1, z, tex["lot"], lid, CLS["parking lot"], (4.0, 4.0))
        self.take(x0, y0, x1, y1)
        along_x = (x1 - x0) >= (y1 - y0)
        L0, L1 = (x0, x1) if along_x else (y0, y1)
        D0, D1 = (y0, y1) if along_x else (x0, x1)
        bay_w, bay_d, aisle = 2.5, 5.0, 6.0
        nb = int((L1 - L0 - 1.0) // bay_w)
        if nb < 2:
            return lid
        start = L0 + (L1 - L0 - nb * bay_w) / 2
        rows = []
        p = D0 + 0.5
        while p + 2 * bay_d + aisle <= D1 - 0.5 + 1e-6:
            rows.append((p, +1))           # bays from p .. p+5, cars nose toward -D (back line at p)
            rows.append((p + bay_d + aisle, -1))
            p += 2 * bay_d + aisle + 0.5
        if not rows and D1 - D0 >= bay_d + aisle:
            rows.append((D0 + 0.5, +1))
        zb = z + 0.005
        row_ids = []
        for ri, (d0, sgn) in enumerate(rows):
            # bay texture: back line at the tile's top row; sgn=+1 puts the back at d0
            if along_x:
                if sgn > 0:
                    mb.quad([start, d0, zb], [nb * bay_w, 0, 0], [0, bay_d, 0], tex["bay"], lid, CLS["parking lot"], (nb, 1))
                else:
                    mb.quad([start + nb * bay_w, d0 + bay_d, zb], [-nb * bay_w, 0, 0], [0, -bay_d, 0], tex["bay"], lid,
                            CLS["parking lot"], (nb, 1))
            else:
                if sgn > 0:
                    mb.quad([d0, start + nb * bay_w, zb], [0, -nb * bay_w, 0], [bay_d, 0, 0], tex["bay"], lid,
                            CLS["parking lot"], (nb, 1))
                else:
                    mb.quad([d0 + bay_d, start, zb], [0, nb * bay_w, 0], [-bay_d, 0, 0], tex["bay"], lid,
                            CLS["parking lot"], (nb, 1))
            ids: list[Optional[int]] = []
            for k in range(nb):
                if r.random() > 0.62:
                    ids.append(None)
                    continue
                lc = start + (k + 0.5) * bay_w
                dc = d0 + bay_d / 2
                cx, cy = (lc, dc) if along_x else (dc, lc)
                nose = (-90.0 if sgn > 0 else 90.0) if along_x else (180.0 if sgn > 0 else 0.0)
                if r.random() < 0.5:
                    nose += 180.0
                cls = self.pick(["car"] * 14 + ["jeep"] * 3 + ["police car"] * 2)
                vid = self._vehicle(cls, cx, cy, z, nose, parked="parking lot", lot=lid, row=ri, bay=k)
                ids.append(vid)
            for k, vid in enumerate(ids):
                if vid is None:
                    continue
                left = ids[k - 1] if k > 0 else None
                right = ids[k + 1] if k + 1 < nb else None
                self.objects[vid - 1].attrs["neighbours"] = [left, right]
            row_ids.append(ids)
        self.objects[lid - 1].attrs["rows"] = row_ids
        # the P sign at the lot's corner
        sx, sy = (x0 + 0.6, y0 + 0.6)
        self._signpost(sx, sy, z, ["PARKING"], "blue", symbol="P", facing=-135.0, parent=lid)
        return lid

    # --- vehicles ------------------------------------------------------------------------------

    def _vehicle(self, cls: str, cx: float, cy: float, z: float, yaw: float, **attrs: Any) -> int:
        r, mb, tex = self.rng, self.mb, self.tex
        atlas = self.atlas
        f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
        lat = np.array([-f[1], f[0], 0.0])
        c = np.array([cx, cy, z])
        C = CLS[cls]
        if cls == "police car":
            paint = T.COLORS["white"]
            oid = self.new(cls, name="POLICE", color="white and blue", facing=yaw, **attrs)
            side = self.cached(("police side",), lambda: T.car_side(r, paint, band=(30, 60, 170), text="POLICE"))
            roof = self.cached(("police roof",), lambda: T.car_roof(r, paint, text="POLICE"))
            L, Wd = 4.6, 1.85
            self._car_body(oid, C, c, yaw, L, Wd, 0.8, 2.4, 0.62, paint, side, roof)
            for s_, col in ((-1, (220, 30, 30)), (1, (30, 60, 230))):
                p = c + lat * s_ * 0.35
                mb.box(p[0], p[1], z + 0.3 + 0.8 + 0.62, yaw, 0.6, 0.35, 0.18, atlas.solid(col), oid, C)
            return oid
        if cls == "truck":
            color_name = self.pick(["white", "blue", "red", "orange", "green"])
            box_name = self.pick(["white", "silver", "blue"])
            oid = self.new(cls, color=color_name, cargo_color=box_name, facing=yaw, **attrs)
            paint = T.COLORS[color_name]
            cab = c + f * 2.9
            mb.box(cab[0], cab[1], z + 0.5, yaw, 2.3, 2.0, 2.3, {"front": self.cached(("truck glass", color_name), lambda: T.car_glass(r, paint, length_m=2.3, height_m=2.3)),
                                                                  "all": atlas.solid(paint)}, oid, C)
            cargo = c - f * 1.1
            mb.box(cargo[0], cargo[1], z + 0.6, yaw, 2.4, 5.6, 2.8, atlas.solid(T.COLORS[box_name]), oid, C)
            self._wheels(oid, C, c, f, lat, (2.9, -0.4, -2.9), 1.15)
            return oid
        if cls == "jeep":
            color_name = self.pick(JEEP_COLORS)
            paint = T.COLORS[color_name]
            oid = self.new(cls, color=color_name, facing=yaw, **attrs)
            side = self.cached(("jeep side", color_name), lambda: T.car_side(r, paint, length_m=4.2, height_m=1.0))
            roof = self.cached(("jeep roof", color_name),
                               lambda: T.car_roof(r, tuple(int(v * 0.9) for v in paint), length_m=2.6, width_m=1.8))
            self._car_body(oid, C, c, yaw, 4.2, 1.95, 1.0, 2.6, 0.85, paint, side, roof, cabin_shift=-0.3, clearance=0.45)
            p = c - f * 2.2
            mb.box(p[0], p[1], z + 0.7, yaw, 0.7, 0.25, 0.7, tex["dark"], oid, C)
            return oid
        color_name = self.pick(CAR_COLORS)
        paint = T.COLORS[color_name]
        oid = self.new(cls, color=color_name, facing=yaw, **attrs)
        side = self.cached(("car side", color_name), lambda: T.car_side(r, paint))
        roof = self.cached(("car roof", color_name), lambda: T.car_roof(r, paint))
        self._car_body(oid, C, c, yaw, 4.4, 1.8, 0.75, 2.3, 0.6, paint, side, roof)
        return oid

    def _car_body(self, oid, C, c, yaw, L, Wd, body_h, cab_l, cab_h, paint, side, roof, cabin_shift=-0.2,
                  clearance=0.3) -> None:
        mb, atlas, r = self.mb, self.atlas, self.rng
        f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
        lat = np.array([-f[1], f[0], 0.0])
        solid = atlas.solid(paint)
        hood = atlas.solid(tuple(int(v * 0.95) for v in paint))
        mb.box(c[0], c[1], c[2] + clearance, yaw, Wd, L, body_h,
               {"left": side, "right": side, "top": hood, "front": atlas.solid(tuple(int(v * 0.8) for v in paint)),
                "all": solid}, oid, C)
        p = c + f * cabin_shift
        glass = self.cached(("glass", paint, cab_l, cab_h), lambda: T.car_glass(r, paint, length_m=cab_l, height_m=cab_h))
        front_glass = self.cached(("glass", paint, Wd, cab_h), lambda: T.car_glass(r, paint, length_m=Wd, height_m=cab_h))
        mb.box(p[0], p[1], c[2] + clearance + body_h, yaw, Wd * 0.9, cab_l, cab_h,
               {"left": glass, "right": glass, "front": front_glass, "back": front_glass, "top": roof}, oid, C)
        self._wheels(oid, C, c, f, lat, (L * 0.32, -L * 0.32), Wd / 2)

    def _wheels(self, oid, C, c, f, lat, offsets, half_w) -> None:
        for a in offsets:
            for s_ in (-1, 1):
                p = c + f * a + lat * s_ * (half_w - 0.05)
                self.mb.box(p[0], p[1], c[2], 0.0, 0.3, 0.7, 0.62, self.tex["dark"], oid, C)

    def _roadside_vehicles(self, xs, ys) -> None:
        """Vehicles parked along the kerbs and standing in the lanes."""
        r = self.rng
        X0, Y0, X1, Y1 = self.ext
        for x in xs:
            w = self.rw_x[x]
            for y in np.arange(Y0 + 10, Y1 - 10, 9.0):
                if any(abs(y - yy) < self.rw_y[yy] / 2 + 8 for yy in ys) or r.random() > 0.22:
                    continue
                side = self.pick([-1, 1])
                cls = self.pick(["car"] * 8 + ["truck"] * 4 + ["police car"] * 1 + ["jeep"] * 2)
                cx = x + side * (w / 2 - 1.8)
                self._vehicle(cls, cx, float(y), 0.0, 90.0 if side > 0 else -90.0, parked="roadside")
        for y in ys:
            w = self.rw_y[y]
            for x in np.arange(X0 + 10, X1 - 10, 9.0):
                if any(abs(x - xx) < self.rw_x[xx] / 2 + 8 for xx in xs) or r.random() > 0.22:
                    continue
                side = self.pick([-1, 1])
                cls = self.pick(["car"] * 8 + ["truck"] * 4 + ["police car"] * 1 + ["jeep"] * 2)
                cy = y + side * (w / 2 - 1.8)
                self._vehicle(cls, float(x), cy, 0.0, 180.0 if side > 0 else 0.0, parked="roadside")

    # --- parks, lawns, facilities ----------------------------------------------------------------

    def _lawn_area(self, rect, trees: bool = True) -> int:
        r, mb = self.rng, self.mb
        x0, y0, x1, y1 = rect
        z = self.SIDEWALK_Z + 0.02
        lid = self.new("lawn", color="green")
        mb.ground(x0, y0, x1, y1, z, self.tex["grass"], lid, CLS["lawn"], (4.0, 4.0))
        if trees:
            area = (x1 - x0) * (y1 - y0)
            for _ in range(int(area / 60)):
                tx, ty = float(r.uniform(x0 + 1.5, x1 - 1.5)), float(r.uniform(y0 + 1.5, y1 - 1.5))
                if self.try_take(tx, ty, 1.0, 1.0):
                    self._tree(tx, ty, z)
        return lid

    def _park_block(self, inner) -> None:
        r, mb = self.rng, self.mb
        x0, y0, x1, y1 = inner
        if x1 - x0 < 16 or y1 - y0 < 16:
            self._lawn_area(inner, trees=True)
            return
        z = self.SIDEWALK_Z + 0.02
        lid = self.new("lawn", color="green", park=True)
        mb.ground(x0, y0, x1, y1, z, self.tex["grass"], lid, CLS["lawn"], (4.0, 4.0))
        cx, cy = float(r.uniform(x0 + 0.35 * (x1 - x0), x1 - 0.35 * (x1 - x0))), float(r.uniform(y0 + 0.35 * (y1 - y0), y1 - 0.35 * (y1 - y0)))
        pid = self.new("sidewalk", color="beige", path=True)
        mb.ground(x0, cy - 1.5, x1, cy + 1.5, z + 0.01, self.tex["plaza"], pid, CLS["sidewalk"], (2.0, 2.0))
        mb.ground(cx - 1.5, y0, cx + 1.5, y1, z + 0.012, self.tex["plaza"], pid, CLS["sidewalk"], (2.0, 2.0))
        self.take(x0, cy - 1.5, x1, cy + 1.5)
        self.take(cx - 1.5, y0, cx + 1.5, y1)
        # pavilion on a plaza near the crossing of the paths
        for _ in range(int(r.integers(1, 4))):
            px = float(r.uniform(x0 + 4, x1 - 4))
            py = float(r.uniform(y0 + 4, y1 - 4))
            if self.try_take(px, py, 3.0, 3.0):
                self._pavilion(px, py, z)
        for _ in range(int(r.integers(2, 5))):
            bx = float(r.uniform(x0 + 2, x1 - 2))
            if self.try_take(bx - 0.0, cy + 2.2, 1.0, 0.4):
                self._bench(bx, cy + 2.2, z, -90.0)
            by = float(r.uniform(y0 + 2, y1 - 2))
            if self.try_take(cx + 2.2, by, 0.4, 1.0):
                self._bench(cx + 2.2, by, z, 180.0)
        if r.random() < 0.7:
            self._garbage_station(cx - 4.5, cy - 4.5, 45.0)
        if r.random() < 0.7:
            self._billboard_standalone(x0 + 5, y1 - 3, z, -45.0)
        if r.random() < 0.6:
            self._poster_stand(cx + 2.5, cy - 2.5, z)
        for _ in range(int((x1 - x0) * (y1 - y0) / 70)):
            tx, ty = float(r.uniform(x0 + 1.5, x1 - 1.5)), float(r.uniform(y0 + 1.5, y1 - 1.5))
            if self.try_take(tx, ty, 1.2, 1.2):
                self._tree(tx, ty, z)
        self._railing_rect(inner, z)

    def _tree(self, x: float, y: float, z: float, street: bool = False) -> int:
        r, mb = self.rng, self.mb
        tid = self.new("tree", color="green")
        h = float(r.uniform(6, 8)) if street else float(r.uniform(5, 9))
        rad = float(r.uniform(1.1, 1.7)) if street else float(r.uniform(1.6, 3.0))
        low = 0.55 if street else 0.35
        mb.prism(x, y, z, z + h * (low + 0.1), 0.18, self.tex["bark"], tid, CLS["tree"], sides=5, top=False)
        mb.blob(x, y, z + h * low, z + h, rad, self.pick(self.tex["leaves"]), tid, CLS["tree"], rng=r)
        return tid

    def _pavilion(self, x: float, y: float, z: float) -> int:
        r, mb = self.rng, self.mb
        cname = self.pick(["white", "red", "green", "brown"])
        col = T.COLORS[cname]
        pid = self.new("pavilion", color=cname)
        for sx in (-1, 1):
            for sy in (-1, 1):
                mb.prism(x + sx * 2.2, y + sy * 2.2, z, z + 2.8, 0.15, self.atlas.solid(col), pid, CLS["pavilion"], sides=6)
        roof_col = tuple(int(v * 0.75) for v in col) if cname != "white" else (200, 60, 50)
        mb.box(x, y, z + 2.8, 0.0, 5.2, 5.2, 0.25, self.atlas.solid(col), pid, CLS["pavilion"], bottom=True)
        mb.disc(x, y, z + 3.05, 3.9, self.atlas.solid(roof_col), pid, CLS["pavilion"], sides=4, apex=1.8)
        mb.box(x, y, z, 0.0, 1.6, 0.6, 0.45, self.atlas.solid((150, 110, 70)), pid, CLS["pavilion"])
        if r.random() < 0.5:  # "green trash cans inside the white pavilion"
            bins = self.atlas.solid(T.COLORS["green"])
            mb.prism(x + 1.4, y - 1.4, z, z + 1.0, 0.3, bins, pid, CLS["pavilion"], sides=6)
            self.objects[pid - 1].attrs["bins_inside"] = "green"
        return pid

    def _bench(self, x: float, y: float, z: float, yaw: float) -> int:
        mb = self.mb
        cname = self.pick(["brown", "green", "grey"])
        col = self.atlas.solid(T.COLORS[cname])
        bid = self.new("bench", color=cname, facing=yaw)
        f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
        mb.box(x, y, z + 0.42, yaw, 1.8, 0.5, 0.08, col, bid, CLS["bench"], bottom=True)
        b = np.array([x, y, 0]) - f * 0.25
        mb.box(b[0], b[1], z + 0.5, yaw, 1.8, 0.06, 0.45, col, bid, CLS["bench"])
        lat = np.array([-f[1], f[0], 0.0])
        for s_ in (-1, 1):
            p = np.array([x, y, 0]) + lat * s_ * 0.8
            mb.box(p[0], p[1], z, yaw, 0.08, 0.45, 0.42, self.tex["metal"], bid, CLS["bench"])
        return bid

    def _garbage_station(self, x: float, y: float, yaw: float) -> Optional[int]:
        if not self.try_take(x, y, 1.9, 1.9):
            return None
        r, mb = self.rng, self.mb
        z = self.SIDEWALK_Z
        palette = [("green", T.COLORS["green"]), ("blue", T.COLORS["blue"]), ("grey", (110, 110, 110)),
                   ("red", T.COLORS["red"])]
        n = int(r.integers(2, 5))
        bins = [palette[int(i)] for i in r.permutation(4)[:n]]
        roof_name = self.pick(["white", "grey", "green", "blue"])
        gid = self.new("garbage station", color=roof_name, bins=[b[0] for b in bins], facing=yaw)
        wall = self.atlas.solid((190, 190, 186))
        f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
        lat = np.array([-f[1], f[0], 0.0])
        c = np.array([x, y, 0.0])
        # a row of coloured bins under a canopy over the back half: lids stay visible from the air
        bw = 3.0 / n
        for k, (_, col) in enumerate(bins):
            p = c + lat * (-1.5 + bw * (k + 0.5)) + f * 0.05
            mb.box(p[0], p[1], z, yaw, bw * 0.85, 1.0, 1.15, {"top": self.atlas.solid(tuple(int(v * 0.8) for v in col)),
                                                             "all": self.atlas.solid(col)}, gid, CLS["garbage station"])
        back = c - f * 0.7
        mb.box(back[0], back[1], z, yaw, 3.4, 0.12, 2.3, wall, gid, CLS["garbage station"])
        for s_ in (-1, 1):
            p = c + lat * s_ * 1.7 - f * 0.2
            mb.box(p[0], p[1], z, yaw, 0.1, 1.1, 2.3, wall, gid, CLS["garbage station"])
        roof = c - f * 0.35
        mb.box(roof[0], roof[1], z + 2.3, yaw, 3.6, 0.9, 0.12, self.atlas.solid(T.COLORS[roof_name]), gid,
               CLS["garbage station"], bottom=True)
        return gid

    def _cabinet(self, x: float, y: float, yaw: float) -> Optional[int]:
        if not self.try_take(x, y, 0.8, 0.6):
            return None
        cname = self.pick(["white", "grey", "green", "silver"])
        col = T.COLORS[cname]
        oid = self.new("cabinet", color=cname, facing=yaw)
        front = self.cached(("cabinet", cname), lambda: T.cabinet_front(self.rng, col))
        self.mb.box(x, y, self.SIDEWALK_Z, yaw, 1.2, 0.6, 1.4, {"front": front, "back": front, "all": self.atlas.solid(col)},
                    oid, CLS["cabinet"])
        return oid

    def _vending(self, x: float, y: float, yaw: float) -> Optional[int]:
        if not self.try_take(x, y, 0.7, 0.7):
            return None
        cname = self.pick(["red", "blue", "white", "green"])
        col = T.COLORS[cname]
        oid = self.new("vending machine", color=cname, facing=yaw)
        front = self.cached(("vending", cname, int(self.rng.integers(2))), lambda: T.vending_front(self.rng, col))
        self.mb.box(x, y, self.SIDEWALK_Z, yaw, 1.0, 0.8, 1.9, {"front": front, "all": self.atlas.solid(col)},
                    oid, CLS["vending machine"])
        return oid

    def _hydrant(self, x: float, y: float) -> Optional[int]:
        if not self.try_take(x, y, 0.3, 0.3):
            return None
        cname = self.pick(["red"] * 4 + ["yellow"])
        col = self.atlas.solid(T.COLORS[cname])
        oid = self.new("fire hydrant", color=cname)
        z = self.SIDEWALK_Z
        self.mb.prism(x, y, z, z + 0.65, 0.16, col, oid, CLS["fire hydrant"], sides=8)
        self.mb.disc(x, y, z + 0.65, 0.2, col, oid, CLS["fire hydrant"], sides=8, apex=0.15)
        self.mb.box(x, y, z + 0.35, 0.0, 0.5, 0.12, 0.12, col, oid, CLS["fire hydrant"], bottom=True)
        return oid

    def _bus_station(self, x: float, y: float, yaw: float) -> int:
        r, mb = self.rng, self.mb
        z = self.SIDEWALK_Z
        f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
        lat = np.array([-f[1], f[0], 0.0])
        roof_name = self.pick(["blue", "green", "red", "silver"])
        oid = self.new("bus station", color=roof_name, facing=yaw)
        title, _ = self.pick(POSTER_TITLES)
        panel = self.atlas.add(T.shelter_panel(r, title))
        glass = self.atlas.solid((150, 178, 190))
        back = np.array([x, y, 0]) - f * 0.8
        mb.box(back[0], back[1], z, yaw, 5.6, 0.08, 2.3, {"front": panel, "back": panel, "all": glass}, oid, CLS["bus station"])
        for s_ in (-1, 1):
            p = np.array([x, y, 0]) + lat * s_ * 2.8
            mb.box(p[0], p[1], z, yaw, 0.08, 1.6, 2.3, glass, oid, CLS["bus station"])
            q = np.array([x, y, 0]) + lat * s_ * 2.8 + f * 0.75
            mb.prism(q[0], q[1], z, z + 2.5, 0.07, self.tex["metal"], oid, CLS["bus station"], sides=4)
        mb.box(x, y, z + 2.5, yaw, 6.2, 2.0, 0.15, self.atlas.solid(T.COLORS[roof_name]), oid, CLS["bus station"], bottom=True)
        seat = np.array([x, y, 0]) - f * 0.5
        mb.box(seat[0], seat[1], z + 0.45, yaw, 3.0, 0.45, 0.08, self.tex["metal"], oid, CLS["bus station"], bottom=True)
        sp = np.array([x, y, 0]) + lat * 3.8 + f * 0.6
        self._signpost(sp[0], sp[1], z, ["BUS STOP"], "blue", symbol="BUS", facing=yaw, parent=oid)
        return oid

    def _signpost(self, x: float, y: float, z: float, lines: list[str], bg: str, symbol: str = "",
                  facing: float = 0.0, parent: Optional[int] = None) -> Optional[int]:
        if not self.try_take(x, y, 0.35, 0.35):
            return None
        mb = self.mb
        pole = self.new("pole", color="grey", carries="sign")
        mb.prism(x, y, z, z + 3.0, 0.06, self.tex["metal"], pole, CLS["pole"], sides=6)
        fg = (250, 250, 250) if bg != "white" else (30, 30, 30)
        img = self.atlas.add(T.text_sign(lines, T.color(bg), fg, 0.8, 1.0, symbol=symbol))
        sid = self.new("sign", name=" ".join(([symbol] if symbol and symbol not in lines[0] else []) + lines),
                       color=bg, orientation="flat", mount="pole", pole=pole, facing=facing, parent=parent)
        f = np.array([math.cos(math.radians(facing)), math.sin(math.radians(facing)), 0.0])
        p = np.array([x, y, 0]) + f * 0.07
        mb.box(p[0], p[1], z + 2.0, facing, 0.8, 0.05, 1.0, {"front": img, "back": img, "all": self.atlas.solid(T.color(bg))},
               sid, CLS["sign"], bottom=True)
        return sid

    def _billboard_standalone(self, x: float, y: float, z: float, yaw: float, on_poles: Optional[bool] = None) -> Optional[int]:
        r, mb = self.rng, self.mb
        if not self.try_take(x, y, 3.5, 3.5):
            return None
        on_poles = bool(r.random() < 0.6) if on_poles is None else on_poles
        title, sub = self.pick(BILLBOARD_TITLES)
        bw, bh = 7.0, 3.2
        img = self.atlas.add(T.poster_art(r, title, sub, bw, bh, px_per_m=28))
        oid = self.new("billboard", name=title, mount="pole" if on_poles else "standalone", facing=yaw,
                       text=f"{title} {sub}")
        base = 5.0 if on_poles else 0.6
        f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
        lat = np.array([-f[1], f[0], 0.0])
        back = self.atlas.solid((120, 120, 124))
        mb.box(x, y, z + base, yaw, bw, 0.35, bh, {"front": img, "back": img if not on_poles else back, "all": back},
               oid, CLS["billboard"], bottom=True)
        if on_poles:
            pole = self.new("pole", color="grey", carries="billboard")
            mb.prism(x, y, z, z + base, 0.3, self.tex["metal"], pole, CLS["pole"], sides=8, top=False)
            self.objects[oid - 1].attrs["pole"] = pole
        else:
            for s_ in (-1, 1):
                p = np.array([x, y, 0]) + lat * s_ * bw * 0.4
                mb.box(p[0], p[1], z, yaw, 0.3, 0.5, base, back, oid, CLS["billboard"])
        return oid

    def _poster_stand(self, x: float, y: float, z: float) -> Optional[int]:
        r, mb = self.rng, self.mb
        if not self.try_take(x, y, 0.8, 0.8):
            return None
        title, sub = self.pick(POSTER_TITLES)
        img = self.atlas.add(T.poster_art(r, title, sub, 1.2, 1.8))
        yaw = float(self.pick([0.0, 90.0, 180.0, -90.0]))
        oid = self.new("poster", name=title, mount="standalone", facing=yaw, text=f"{title} {sub}")
        mb.box(x, y, z + 0.3, yaw, 1.3, 0.2, 1.9, {"front": img, "back": img, "all": self.atlas.solid((60, 60, 64))},
               oid, CLS["poster"])
        mb.box(x, y, z, yaw, 0.9, 0.5, 0.3, self.tex["metal"], oid, CLS["poster"])
        return oid

    def _street_light(self, x: float, y: float, z: float, toward: np.ndarray, poster: bool) -> Optional[int]:
        if not self.try_take(x, y, 0.3, 0.3):
            return None
        mb = self.mb
        pid = self.new("pole", color="grey", carries="light")
        mb.prism(x, y, z, z + 7.5, 0.1, self.tex["metal"], pid, CLS["pole"], sides=6)
        h = np.array([x, y, 0]) + toward * 1.0
        mb.box(h[0], h[1], z + 7.3, math.degrees(math.atan2(toward[1], toward[0])), 0.3, 2.0, 0.2, self.tex["metal"], pid,
               CLS["pole"], bottom=True)
        if poster:
            title, sub = self.pick(POSTER_TITLES)
            img = self.atlas.add(T.poster_art(self.rng, title, sub, 0.8, 1.6))
            yaw = math.degrees(math.atan2(toward[1], toward[0])) + 90.0
            oid = self.new("poster", name=title, mount="pole", pole=pid, facing=yaw, text=f"{title} {sub}")
            mb.box(x, y, z + 2.6, yaw, 0.8, 0.22, 1.6, {"front": img, "back": img, "all": self.tex["metal"]}, oid,
                   CLS["poster"], bottom=True)
        return pid

    def _railing_run(self, p0: np.ndarray, p1: np.ndarray, z: float, color_name: str) -> int:
        mb = self.mb
        col = self.atlas.solid(T.COLORS[color_name])
        rid = self.new("railing", color=color_name)
        d = p1 - p0
        length = float(np.linalg.norm(d))
        yaw = math.degrees(math.atan2(d[1], d[0])) + 90.0
        mid = (p0 + p1) / 2
        for hgt in (0.45, 0.95):
            mb.box(mid[0], mid[1], z + hgt, yaw, length, 0.06, 0.06, col, rid, CLS["railing"], bottom=True)
        n = max(2, int(length / 1.6) + 1)
        for t in np.linspace(0, 1, n):
            q = p0 + t * d
            mb.box(q[0], q[1], z, yaw, 0.07, 0.07, 1.0, col, rid, CLS["railing"])
        return rid

    def _railing_rect(self, inner, z: float) -> None:
        r = self.rng
        x0, y0, x1, y1 = inner
        cname = self.pick(["white", "green", "black", "grey"])
        corners = [np.array(p, float) for p in ((x0 + 0.3, y0 + 0.3), (x1 - 0.3, y0 + 0.3), (x1 - 0.3, y1 - 0.3), (x0 + 0.3, y1 - 0.3))]
        for i in range(4):
            a, b = corners[i], corners[(i + 1) % 4]
            if r.random() < 0.75:
                # leave an opening in the middle for the path
                m1, m2 = a + 0.42 * (b - a), a + 0.58 * (b - a)
                self._railing_run(a, m1, z, cname)
                self._railing_run(m2, b, z, cname)

    def _street_furniture(self, b, kind: str) -> None:
        """Trees, lights, hydrants, benches, vending machines, cabinets, bus stations on the sidewalk."""
        r = self.rng
        x0, y0, x1, y1 = b
        z = self.SIDEWALK_Z
        edges = [(np.array([x0, y0 + 1.2]), np.array([x1, y0 + 1.2]), np.array([0, 1.0]), -90.0),
                 (np.array([x0, y1 - 1.2]), np.array([x1, y1 - 1.2]), np.array([0, -1.0]), 90.0),
                 (np.array([x0 + 1.2, y0]), np.array([x0 + 1.2, y1]), np.array([1.0, 0]), 180.0),
                 (np.array([x1 - 1.2, y0]), np.array([x1 - 1.2, y1]), np.array([-1.0, 0]), 0.0)]
        for a, e, inward, out_yaw in edges:
            d = e - a
            L = float(np.linalg.norm(d))
            u = d / L
            outward = -np.array([inward[0], inward[1], 0.0])
            t = 4.0
            light_every = 24.0
            next_light = float(r.uniform(2, 10))
            while t < L - 4.0:
                p = a + u * t
                if t >= next_light:
                    self._street_light(p[0], p[1], z, outward, poster=bool(r.random() < 0.15))
                    next_light += light_every
                    t += 1.5
                    continue
                roll = r.random()
                if roll < 0.16 and kind != "park":  # sparse and slim: street trees must not hide every signboard
                    if self.try_take(p[0], p[1], 1.0, 1.0):
                        self._tree(p[0], p[1], z, street=True)
                elif roll < 0.34:
                    self._hydrant(p[0], p[1])
                elif roll < 0.38:
                    q = p + inward * 0.4
                    if self.try_take(q[0], q[1], 1.0, 1.0):
                        self._bench(q[0], q[1], z, out_yaw)
                elif roll < 0.42:
                    q = p + inward * 0.8
                    self._vending(q[0], q[1], out_yaw)
                elif roll < 0.45:
                    self._cabinet(p[0], p[1], out_yaw)
                elif roll < 0.48 and L > 30:
                    q = p + inward * 0.3
                    if self.try_take(q[0], q[1], 3.8, 3.8):
                        self._bus_station(q[0], q[1], out_yaw)
                        t += 6.0
                elif roll < 0.50:
                    self._poster_stand(p[0], p[1], z)
                elif roll < 0.52:
                    q = p + inward * 1.1
                    if self._garbage_station(q[0], q[1], out_yaw):
                        t += 2.0
                elif roll < 0.535:
                    q = p + inward * 0.8
                    self._billboard_standalone(q[0], q[1], z, out_yaw, on_poles=True)
                t += float(r.uniform(2.5, 5.0))
        if r.random() < 0.3:  # kerb railing along one edge
            a, e, inward, _ = edges[int(r.integers(4))]
            d = e - a
            self._railing_run(a + 0.25 * d - inward * 0.9, a + 0.6 * d - inward * 0.9, z, self.pick(["white", "grey"]))

    # --- finishing ---------------------------------------------------------------------------

    def finish(self) -> City:
        V, F, A, I = self.mb.arrays()
        n = len(self.objects)
        lo = np.full((n + 1, 3), np.inf)
        hi = np.full((n + 1, 3), -np.inf)
        inst_v = np.repeat(I[:, 0], 3)
        pts = V[F.reshape(-1)].astype(np.float64)
        np.minimum.at(lo, inst_v, pts)
        np.maximum.at(hi, inst_v, pts)
        s = self.spec
        X0, Y0, X1, Y1 = self.ext
        if self.outskirts:
            lo[self.outskirts] = (X0 - 1000, Y0 - 1000, GROUND_Z)
            hi[self.outskirts] = (X1 + 1000, Y1 + 1000, GROUND_Z)
        for o in self.objects:
            o.aabb_min, o.aabb_max = lo[o.id], hi[o.id]
            o.center = (lo[o.id] + hi[o.id]) / 2.0
            o.attrs["category"] = CATEGORY_OF.get(o.cls)
            o.attrs["in_bounds"] = bool(abs(o.center[0]) <= s.x_half and abs(o.center[1]) <= s.y_half
                                        and o.id != self.outskirts)
            if "facing" in o.attrs and o.attrs["facing"] is not None:
                o.attrs["facing"] = float(((o.attrs["facing"] + 180.0) % 360.0) - 180.0)
                o.attrs["facing_dir"] = COMPASS[int(round(o.attrs["facing"] / 45.0)) % 8]
        self._near()
        city = City(s, 0, self.objects, V, F, A, I, self.atlas.finish())
        city.outskirts_id = self.outskirts or -1
        city.extent = self.ext
        return city

    def _near(self) -> None:
        objs = [o for o in self.objects if o.cls in NOTABLE]
        lo = np.array([o.aabb_min[:2] for o in objs])
        hi = np.array([o.aabb_max[:2] for o in objs])
        ids = np.array([o.id for o in objs])
        for o in self.objects:
            if not o.attrs.get("in_bounds") or o.cls in ("road", "sidewalk") or o.id == self.outskirts:
                continue
            gap = np.linalg.norm(np.maximum(0, np.maximum(lo - o.aabb_max[:2], o.aabb_min[:2] - hi)), axis=1)
            sel = np.nonzero((gap < NEAR_M) & (ids != o.id))[0]
            sel = sel[np.argsort(gap[sel], kind="stable")]
            o.attrs["near_ids"] = [int(ids[k]) for k in sel]
            o.attrs["near"] = sorted({objs[k].cls for k in sel})


_CACHE: "OrderedDict[tuple[str, int], City]" = OrderedDict()
_CACHE_LOCK = threading.Lock()
CACHE_SIZE = 6


def build_city(scene_id: str, seed: int) -> City:
    """The city of scene `scene_id` generated from `seed` (same inputs, same city; cached)."""
    key = (str(scene_id), int(seed))
    with _CACHE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
    gen = CityBuilder(scene_spec(key[0]), key[1])
    gen.generate()
    city = gen.finish()
    city.seed = key[1]
    with _CACHE_LOCK:
        _CACHE[key] = city
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return city
