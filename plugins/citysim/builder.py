"""How a city is made: `build_city(scene_id, seed)` -> `City` (deterministic, cached per process).

`CityBuilder` holds the state every part of the generator shares (one rng, the mesh, the atlas
and its shared tiles, the objects, the footprints already taken) and the bookkeeping on it.
What fills the city lives in its own modules, each a set of functions taking the builder:
`layout` (the road grid and its blocks), `blocks` (what fills a block), `buildings`,
`vehicles`, `furniture` (street furniture, trees, facilities), `signs` (free-standing signs,
billboards, posters); `assemble` turns the finished builder into a `City`.

A city is a function of its scene and seed alone: one rng seeded from both, drawn from in a
fixed order (tests/test_citysim_city_identity.py holds digests of all six scenes). So it is kept
on disk too, keyed by citysim's sources (`avos_plugins.citysim.cache`).
"""
from __future__ import annotations

import hashlib
import threading
from collections import OrderedDict
from typing import Any, Optional

import numpy as np

from avos_plugins.citysim import layout
from avos_plugins.citysim import textures as T
from avos_plugins.citysim.assemble import assemble
from avos_plugins.citysim.cache import cached
from avos_plugins.citysim.city import City, CityObject
from avos_plugins.citysim.mesh import MeshBuilder
from avos_plugins.citysim.scenes import SceneSpec, scene_spec


def _rng_for(scene_id: str, seed: int) -> np.random.Generator:
    digest = hashlib.sha256(f"citysim:{scene_id}:{int(seed)}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def shared_tiles(r: np.random.Generator, a: T.Atlas) -> tuple[dict[str, Any], dict[float, T.Tex]]:
    """The atlas tiles many objects share (paving, grass, roofs, metal, ...) and the road tiles per width."""
    tex = {
        "paving": a.add(T.paving(r), repeat=True), "plaza": a.add(T.paving(r, (196, 186, 170)), repeat=True), "kerb": a.solid((150, 150, 146)),
        "grass": a.add(T.grass(r), repeat=True), "bay": a.add(T.parking_bay(r), repeat=True), "lot": a.add(T.asphalt(r, 16, 16), repeat=True),
        "asphalt": a.add(T.asphalt(r, 16, 16), repeat=True), "crossing": a.add(T.crossing_tile(r), repeat=True), "roof": a.add(T.roof(r), repeat=True),
        "leaves": [a.add(T.leaves(r, c)) for c in ((56, 110, 46), (72, 128, 52), (44, 92, 50), (96, 130, 60))],
        "bark": a.add(T.bark(r)), "metal": a.solid((90, 92, 96)), "dark": a.solid((28, 28, 30)),
        "glass": a.solid((60, 80, 92)), "white": a.solid(T.COLORS["white"]), "light": a.solid((250, 240, 200)),
    }
    road_tex = {w: a.add(T.road_tile(r, w), repeat=True) for w in (10.0, 14.0)}
    return tex, road_tex


class CityBuilder:
    """The generator's state: rng, mesh, atlas, objects and the footprints already taken.

    `generate()` lays out the procedural city; tests and hand-made scenes can instead add
    objects with `new()` and geometry with `mb` (a `MeshBuilder`), then call `finish()`.
    """

    def __init__(self, spec: SceneSpec, seed: int):
        self.spec, self.seed, self.rng = spec, int(seed), _rng_for(spec.scene_id, seed)
        self.mb = MeshBuilder()
        self.atlas = T.Atlas()
        self.objects: list[CityObject] = []
        self.taken: list[tuple[float, float, float, float]] = []
        s = spec
        self.ext = (-s.x_half - s.margin, -s.y_half - s.margin, s.x_half + s.margin, s.y_half + s.margin)
        self.outskirts = 0  # id of the open fields around the city (0: none, as in hand-made worlds)
        self.shop_names: list[str] = []  # names already given, so shops of one city do not repeat them
        self._tex_cache: dict = {}
        self.tex, self.road_tex = shared_tiles(self.rng, self.atlas)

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

    def cached(self, key, draw) -> "T.Tex":
        """An atlas tile shared by every object with the same look (vehicle paint, storefronts)."""
        if key not in self._tex_cache:
            self._tex_cache[key] = self.atlas.add(draw())
        return self._tex_cache[key]

    def pick(self, seq):
        return seq[int(self.rng.integers(len(seq)))]

    def generate(self) -> None:
        """Lay out the procedural city of the spec (see `avos_plugins.citysim.layout`)."""
        layout.generate(self)

    def finish(self) -> City:
        return assemble(self)


_CACHE: "OrderedDict[tuple[str, int], City]" = OrderedDict()
_CACHE_LOCK = threading.Lock()
CACHE_SIZE = 6


def _city_data(scene_id: str, seed: int) -> dict[str, Any]:
    """What `City` is made of (its constructor's arguments but the spec and seed): what the disk cache keeps."""
    gen = CityBuilder(scene_spec(scene_id), seed)
    gen.generate()
    c = gen.finish()
    return dict(objects=c.objects, vertices=c.vertices, triangles=c.triangles, tri_attr=c.tri_attr, tri_ids=c.tri_ids,
                atlas=c.atlas, outskirts_id=c.outskirts_id, extent=c.extent, closed=c.closed)


def build_city(scene_id: str, seed: int) -> City:
    """The city of scene `scene_id` generated from `seed` (same inputs, same city; cached in the
    process and on disk, `avos_plugins.citysim.cache`: a large scene takes seconds to generate)."""
    key = (str(scene_id), int(seed))
    with _CACHE_LOCK:
        if key in _CACHE:
            _CACHE.move_to_end(key)
            return _CACHE[key]
    city = City(scene_spec(key[0]), key[1], **cached(f"{key[0]}-{key[1]}", lambda: _city_data(*key)))
    with _CACHE_LOCK:
        _CACHE[key] = city
        while len(_CACHE) > CACHE_SIZE:
            _CACHE.popitem(last=False)
    return city
