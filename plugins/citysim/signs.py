"""Free-standing signs: a sign on its own pole (parking, bus stop), billboards on poles or feet, and
poster stands.

Signs on buildings are made with their building (`avos_plugins.citysim.buildings`); these stand on
sidewalks, lots and lawns wherever the placing code puts them.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Optional

import numpy as np

from avos_plugins.citysim import textures as T
from avos_plugins.citysim.catalog import BILLBOARD_TITLES, POSTER_TITLES
from avos_plugins.citysim.city import CLS

if TYPE_CHECKING:
    from avos_plugins.citysim.builder import CityBuilder


def signpost(g: CityBuilder, x: float, y: float, z: float, lines: list[str], bg: str, symbol: str = "",
              facing: float = 0.0, parent: Optional[int] = None) -> Optional[int]:
    if not g.try_take(x, y, 0.35, 0.35):
        return None
    mb = g.mb
    pole = g.new("pole", color="grey", carries="sign")
    mb.prism(x, y, z, z + 3.0, 0.06, g.tex["metal"], pole, CLS["pole"], sides=6)
    fg = (250, 250, 250) if bg != "white" else (30, 30, 30)
    img = g.atlas.add(T.text_sign(lines, T.color(bg), fg, 0.8, 1.0, symbol=symbol))
    sid = g.new("sign", name=" ".join(([symbol] if symbol and symbol not in lines[0] else []) + lines),
                   color=bg, orientation="flat", mount="pole", pole=pole, facing=facing, parent=parent)
    f = np.array([math.cos(math.radians(facing)), math.sin(math.radians(facing)), 0.0])
    p = np.array([x, y, 0]) + f * 0.07
    mb.box(p[0], p[1], z + 2.0, facing, 0.8, 0.05, 1.0, {"front": img, "back": img, "all": g.atlas.solid(T.color(bg))},
           sid, CLS["sign"], bottom=True)
    return sid


def billboard_standalone(g: CityBuilder, x: float, y: float, z: float, yaw: float,
                         on_poles: Optional[bool] = None) -> Optional[int]:
    r, mb = g.rng, g.mb
    if not g.try_take(x, y, 3.5, 3.5):
        return None
    on_poles = bool(r.random() < 0.6) if on_poles is None else on_poles
    title, sub = g.pick(BILLBOARD_TITLES)
    bw, bh = 7.0, 3.2
    img = g.atlas.add(T.poster_art(r, title, sub, bw, bh, px_per_m=28))
    oid = g.new("billboard", name=title, mount="pole" if on_poles else "standalone", facing=yaw,
                   text=f"{title} {sub}")
    base = 5.0 if on_poles else 0.6
    f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
    lat = np.array([-f[1], f[0], 0.0])
    back = g.atlas.solid((120, 120, 124))
    mb.box(x, y, z + base, yaw, bw, 0.35, bh, {"front": img, "back": img if not on_poles else back, "all": back},
           oid, CLS["billboard"], bottom=True)
    if on_poles:
        pole = g.new("pole", color="grey", carries="billboard")
        mb.prism(x, y, z, z + base, 0.3, g.tex["metal"], pole, CLS["pole"], sides=8, top=False)
        g.objects[oid - 1].attrs["pole"] = pole
    else:
        for s_ in (-1, 1):
            p = np.array([x, y, 0]) + lat * s_ * bw * 0.4
            mb.box(p[0], p[1], z, yaw, 0.3, 0.5, base, back, oid, CLS["billboard"])
    return oid


def poster_stand(g: CityBuilder, x: float, y: float, z: float) -> Optional[int]:
    r, mb = g.rng, g.mb
    if not g.try_take(x, y, 0.8, 0.8):
        return None
    title, sub = g.pick(POSTER_TITLES)
    img = g.atlas.add(T.poster_art(r, title, sub, 1.2, 1.8))
    yaw = float(g.pick([0.0, 90.0, 180.0, -90.0]))
    oid = g.new("poster", name=title, mount="standalone", facing=yaw, text=f"{title} {sub}")
    mb.box(x, y, z + 0.3, yaw, 1.3, 0.2, 1.9, {"front": img, "back": img, "all": g.atlas.solid((60, 60, 64))},
           oid, CLS["poster"])
    mb.box(x, y, z, yaw, 0.9, 0.5, 0.3, g.tex["metal"], oid, CLS["poster"])
    return oid
