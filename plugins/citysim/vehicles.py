"""Vehicles: cars, police cars, jeeps and trucks as painted boxes on wheels, facing a given yaw.

Their looks (paint, side and roof tiles) are shared through `CityBuilder.cached`, so a city of a
thousand cars has a few dozen vehicle tiles in its atlas.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from avos_plugins.citysim import textures as T
from avos_plugins.citysim.catalog import CAR_COLORS, JEEP_COLORS
from avos_plugins.citysim.city import CLS

if TYPE_CHECKING:
    from avos_plugins.citysim.builder import CityBuilder


def vehicle(g: CityBuilder, cls: str, cx: float, cy: float, z: float, yaw: float, **attrs: Any) -> int:
    r, mb, tex = g.rng, g.mb, g.tex
    atlas = g.atlas
    f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
    lat = np.array([-f[1], f[0], 0.0])
    c = np.array([cx, cy, z])
    C = CLS[cls]
    if cls == "police car":
        paint = T.COLORS["white"]
        oid = g.new(cls, name="POLICE", color="white and blue", facing=yaw, **attrs)
        side = g.cached(("police side",), lambda: T.car_side(r, paint, band=(30, 60, 170), text="POLICE"))
        roof = g.cached(("police roof",), lambda: T.car_roof(r, paint, text="POLICE"))
        L, Wd = 4.6, 1.85
        car_body(g, oid, C, c, yaw, L, Wd, 0.8, 2.4, 0.62, paint, side, roof)
        for s_, col in ((-1, (220, 30, 30)), (1, (30, 60, 230))):
            p = c + lat * s_ * 0.35
            mb.box(p[0], p[1], z + 0.3 + 0.8 + 0.62, yaw, 0.6, 0.35, 0.18, atlas.solid(col), oid, C)
        return oid
    if cls == "truck":
        color_name = g.pick(["white", "blue", "red", "orange", "green"])
        box_name = g.pick(["white", "silver", "blue"])
        oid = g.new(cls, color=color_name, cargo_color=box_name, facing=yaw, **attrs)
        paint = T.COLORS[color_name]
        cab = c + f * 2.9
        mb.box(cab[0], cab[1], z + 0.5, yaw, 2.3, 2.0, 2.3, {"front": g.cached(("truck glass", color_name), lambda: T.car_glass(r, paint, length_m=2.3, height_m=2.3)),
                                                              "all": atlas.solid(paint)}, oid, C)
        cargo = c - f * 1.1
        mb.box(cargo[0], cargo[1], z + 0.6, yaw, 2.4, 5.6, 2.8, atlas.solid(T.COLORS[box_name]), oid, C)
        wheels(g, oid, C, c, f, lat, (2.9, -0.4, -2.9), 1.15)
        return oid
    if cls == "jeep":
        color_name = g.pick(JEEP_COLORS)
        paint = T.COLORS[color_name]
        oid = g.new(cls, color=color_name, facing=yaw, **attrs)
        side = g.cached(("jeep side", color_name), lambda: T.car_side(r, paint, length_m=4.2, height_m=1.0))
        roof = g.cached(("jeep roof", color_name),
                           lambda: T.car_roof(r, tuple(int(v * 0.9) for v in paint), length_m=2.6, width_m=1.8))
        car_body(g, oid, C, c, yaw, 4.2, 1.95, 1.0, 2.6, 0.85, paint, side, roof, cabin_shift=-0.3, clearance=0.45)
        p = c - f * 2.2
        mb.box(p[0], p[1], z + 0.7, yaw, 0.7, 0.25, 0.7, tex["dark"], oid, C)
        return oid
    color_name = g.pick(CAR_COLORS)
    paint = T.COLORS[color_name]
    oid = g.new(cls, color=color_name, facing=yaw, **attrs)
    side = g.cached(("car side", color_name), lambda: T.car_side(r, paint))
    roof = g.cached(("car roof", color_name), lambda: T.car_roof(r, paint))
    car_body(g, oid, C, c, yaw, 4.4, 1.8, 0.75, 2.3, 0.6, paint, side, roof)
    return oid


def car_body(g: CityBuilder, oid, C, c, yaw, L, Wd, body_h, cab_l, cab_h, paint, side, roof, cabin_shift=-0.2,
              clearance=0.3) -> None:
    mb, atlas, r = g.mb, g.atlas, g.rng
    f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
    lat = np.array([-f[1], f[0], 0.0])
    solid = atlas.solid(paint)
    hood = atlas.solid(tuple(int(v * 0.95) for v in paint))
    mb.box(c[0], c[1], c[2] + clearance, yaw, Wd, L, body_h,
           {"left": side, "right": side, "top": hood, "front": atlas.solid(tuple(int(v * 0.8) for v in paint)),
            "all": solid}, oid, C)
    p = c + f * cabin_shift
    glass = g.cached(("glass", paint, cab_l, cab_h), lambda: T.car_glass(r, paint, length_m=cab_l, height_m=cab_h))
    front_glass = g.cached(("glass", paint, Wd, cab_h), lambda: T.car_glass(r, paint, length_m=Wd, height_m=cab_h))
    mb.box(p[0], p[1], c[2] + clearance + body_h, yaw, Wd * 0.9, cab_l, cab_h,
           {"left": glass, "right": glass, "front": front_glass, "back": front_glass, "top": roof}, oid, C)
    wheels(g, oid, C, c, f, lat, (L * 0.32, -L * 0.32), Wd / 2)


def wheels(g: CityBuilder, oid, C, c, f, lat, offsets, half_w) -> None:
    for a in offsets:
        for s_ in (-1, 1):
            p = c + f * a + lat * s_ * (half_w - 0.05)
            g.mb.box(p[0], p[1], c[2], 0.0, 0.3, 0.7, 0.62, g.tex["dark"], oid, C)
