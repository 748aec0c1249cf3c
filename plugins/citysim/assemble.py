"""Turns a finished generator into a `City`: the mesh arrays, the atlas image and what every object
knows about itself once all geometry exists (its bounds, category, compass facing, neighbours).

These facts depend on the whole city, never on the order objects were placed in, so they are
computed in one pass at the end rather than by the code that places each object.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from avos_plugins.citysim.city import CATEGORY_OF, GROUND_Z, City, CityObject

if TYPE_CHECKING:
    from avos_plugins.citysim.builder import CityBuilder

# Classes worth naming as context ("near the parking lot") in `attrs["near"]`.
NOTABLE = ("parking lot", "lawn", "building", "shop", "billboard", "bus station", "garbage station",
           "vending machine", "fire hydrant", "bench", "pavilion", "cabinet", "tree", "car", "police car",
           "truck", "jeep", "railing", "sign", "poster")
COMPASS = ("east", "north-east", "north", "north-west", "west", "south-west", "south", "south-east")  # ENU yaw / 45
NEAR_M = 8.0  # footprint gap below which two objects are "near" each other


def assemble(g: CityBuilder) -> City:
    """The city `g` has built: its objects completed with bounds and derived attributes."""
    V, F, A, I, closed = g.mb.arrays()
    object_bounds(g.objects, V, F, I, g.outskirts, g.ext)
    derived_attrs(g.objects, g.spec, g.outskirts)
    near(g.objects, g.outskirts)
    return City(g.spec, g.seed, g.objects, V, F, A, I, g.atlas.finish(), outskirts_id=g.outskirts or -1, extent=g.ext,
                closed=closed)


def object_bounds(objects: list[CityObject], V, F, I, outskirts: int, ext) -> None:
    """Each object's AABB and centre from its triangles; the outskirts span the open fields."""
    n = len(objects)
    lo = np.full((n + 1, 3), np.inf)
    hi = np.full((n + 1, 3), -np.inf)
    inst_v = np.repeat(I[:, 0], 3)
    pts = V[F.reshape(-1)].astype(np.float64)
    np.minimum.at(lo, inst_v, pts)
    np.maximum.at(hi, inst_v, pts)
    X0, Y0, X1, Y1 = ext
    if outskirts:
        lo[outskirts] = (X0 - 1000, Y0 - 1000, GROUND_Z)
        hi[outskirts] = (X1 + 1000, Y1 + 1000, GROUND_Z)
    for o in objects:
        o.aabb_min, o.aabb_max = lo[o.id], hi[o.id]
        o.center = (lo[o.id] + hi[o.id]) / 2.0


def derived_attrs(objects: list[CityObject], spec, outskirts: int) -> None:
    """category, in_bounds (centre inside the scene bounds) and a normalised facing with its compass word."""
    for o in objects:
        o.attrs["category"] = CATEGORY_OF.get(o.cls)
        o.attrs["in_bounds"] = bool(abs(o.center[0]) <= spec.x_half and abs(o.center[1]) <= spec.y_half
                                    and o.id != outskirts)
        if "facing" in o.attrs and o.attrs["facing"] is not None:
            o.attrs["facing"] = float(((o.attrs["facing"] + 180.0) % 360.0) - 180.0)
            o.attrs["facing_dir"] = COMPASS[int(round(o.attrs["facing"] / 45.0)) % 8]


def near(objects: list[CityObject], outskirts: int) -> None:
    """near_ids (nearest first) and near (class names) of the notable objects within `NEAR_M`."""
    objs = [o for o in objects if o.cls in NOTABLE]
    lo = np.array([o.aabb_min[:2] for o in objs])
    hi = np.array([o.aabb_max[:2] for o in objs])
    ids = np.array([o.id for o in objs])
    for o in objects:
        if not o.attrs.get("in_bounds") or o.cls in ("road", "sidewalk") or o.id == outskirts:
            continue
        gap = np.linalg.norm(np.maximum(0, np.maximum(lo - o.aabb_max[:2], o.aabb_min[:2] - hi)), axis=1)
        sel = np.nonzero((gap < NEAR_M) & (ids != o.id))[0]
        sel = sel[np.argsort(gap[sel], kind="stable")]
        o.attrs["near_ids"] = [int(ids[k]) for k in sel]
        o.attrs["near"] = sorted({objs[k].cls for k in sel})
