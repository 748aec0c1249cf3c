"""Buildings: the volumes, facades and roofs of one building on its lot, the shops and signboards of
its ground floor, and what hangs on its walls and roof (name signs, blade signs, billboards, posters).

A building is the densest object of the city and the one most target texts describe ("the white
building with 6 floors", "the blue signboard of Golden Bakery"), so all of it is made in one place.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from avos_plugins.citysim import textures as T
from avos_plugins.citysim.catalog import (BILLBOARD_TITLES, BLADE_WORDS, CHAINS, GLASS, NAME_WORDS, POSTER_TITLES,
                                     SHOP_TYPES, SIGN_COLORS, TOWER_NAMES, WALLS)
from avos_plugins.citysim.city import CLS, SIDEWALK_Z

if TYPE_CHECKING:
    from avos_plugins.citysim.builder import CityBuilder


def shop_name(g: CityBuilder) -> tuple[str, str]:
    r = g.rng
    if r.random() < 0.12:
        return CHAINS[int(r.integers(len(CHAINS)))]
    for _ in range(20):
        kind = list(SHOP_TYPES)[int(r.integers(len(SHOP_TYPES)))]
        word = NAME_WORDS[int(r.integers(len(NAME_WORDS)))]
        suffix = SHOP_TYPES[kind][int(r.integers(len(SHOP_TYPES[kind])))]
        name = f"{word} {suffix}"
        if name not in g.shop_names:
            g.shop_names.append(name)
            return name, kind
    return name, kind


def building(g: CityBuilder, lot, yaw: float) -> None:
    """A building filling `lot` (x0, y0, x1, y1) with its front facing `yaw` (a multiple of 90)."""
    r, mb, tex = g.rng, g.mb, g.tex
    x0, y0, x1, y1 = lot
    z0 = SIDEWALK_Z
    front_axis_x = yaw in (90.0, -90.0)  # the facade runs along x
    frontage = (x1 - x0) if front_axis_x else (y1 - y0)
    depth_avail = (y1 - y0) if front_axis_x else (x1 - x0)
    depth = float(max(6.0, depth_avail - r.uniform(0, 3)))
    f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0]).round(6)
    # keep the front flush with the lot's street side, shrink from the back
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    shift = (depth_avail - depth) / 2
    cx, cy = cx + f[0] * shift, cy + f[1] * shift
    floors = int(r.integers(g.spec.floors[0], g.spec.floors[1] + 1))
    height = 4.5 + 3.5 * (floors - 1)
    wall_name, wall = WALLS[int(r.integers(len(WALLS)))]
    glass = GLASS[int(r.integers(len(GLASS)))]
    kind = int(r.integers(3))
    up = g.atlas.add(T.facade_tile(r, wall, glass, kind=kind), repeat=True)
    ground_tex = g.atlas.add(T.ground_wall_tile(r, wall), repeat=True)
    commercial = r.random() < 0.75
    named = floors >= 5 and r.random() < 0.35
    name = None
    if named:
        name = f"{g.pick(NAME_WORDS)} {g.pick(TOWER_NAMES)}"
    bid = g.new("building", name=name, color=wall_name, floors=floors, height=round(height, 1),
                   facing=yaw, commercial=commercial)
    g.take(cx - (frontage if front_axis_x else depth) / 2, cy - (depth if front_axis_x else frontage) / 2,
              cx + (frontage if front_axis_x else depth) / 2, cy + (depth if front_axis_x else frontage) / 2)
    lat = np.array([-f[1], f[0], 0.0])
    c = np.array([cx, cy, 0.0])
    rim = g.atlas.solid(tuple(int(v * 0.8) for v in wall))

    def volume(cc, fr: float, dp: float, zb: float, h: float, ground: bool) -> None:
        """Walls (a ground-floor band when `ground`), roof and parapet of one box of the building."""
        with mb.closed():  # open only at its base, which stands on the ground or on the box below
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
        g.objects[bid - 1].attrs["podium"] = True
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
        shops(g, bid, front_c, f, lat, frontage, yaw)
    else:
        wall_extras(g, bid, front_c, f, lat, frontage, yaw)
    if named and name:
        sw = min(fr_top * 0.7, 2.0 + 0.7 * len(name))
        bg = g.pick(["white", "blue", "red", "black"])
        fg = (250, 250, 250) if bg != "white" else (30, 40, 120)
        img = T.signboard(name.upper(), T.color(bg), fg, sw, 1.6, px_per_m=40, logo=False)
        sid = g.new("sign", name=name, color=bg, orientation="flat", mount="wall", parent=bid, facing=yaw)
        p = top_front + f * 0.15
        mb.box(p[0], p[1], top - 2.2, yaw, sw, 0.3, 1.6, {"front": g.atlas.add(img), "all": g.atlas.solid(T.color(bg))},
               sid, CLS["sign"], bottom=True)
    if floors >= 4 and r.random() < 0.25:
        # on the street facade above the shops: neighbours hide side walls
        n = f
        pc = top_front + n * 0.2 + lat * float(r.uniform(-0.2, 0.2) * fr_top)
        title, sub = g.pick(BILLBOARD_TITLES)
        bw, bh = min(fr_top * 0.6, 10.0), min(5.0, (height - (8.0 if tower else 0.0) - 6) * 0.6)
        if bh > 2:
            img = T.poster_art(r, title, sub, bw, bh, px_per_m=24)
            oid = g.new("billboard", name=title, color=None, mount="wall", parent=bid,
                           facing=float(math.degrees(math.atan2(n[1], n[0]))), text=f"{title} {sub}")
            mb.box(pc[0], pc[1], z0 + height - bh - 1.5, math.degrees(math.atan2(n[1], n[0])), bw, 0.3, bh,
                   {"front": g.atlas.add(img), "all": tex["metal"]}, oid, CLS["billboard"], bottom=True)
    if r.random() < 0.12:
        title, sub = g.pick(BILLBOARD_TITLES)
        img = T.poster_art(r, title, sub, 8, 3.5, px_per_m=24)
        oid = g.new("billboard", name=title, mount="roof", parent=bid, facing=yaw, text=f"{title} {sub}")
        p = top_front - f * 1.5
        mb.box(p[0], p[1], top + 1.2, yaw, min(8.0, fr_top * 0.8), 0.3, 3.5,
               {"front": g.atlas.add(img), "all": tex["metal"]}, oid, CLS["billboard"], bottom=True)
        for s_ in (-1, 1):
            q = p + lat * s_ * min(3.0, fr_top * 0.3)
            mb.prism(q[0], q[1], top, top + 1.2, 0.12, tex["metal"], oid, CLS["billboard"], sides=4)


def shops(g: CityBuilder, bid: int, front_c, f, lat, frontage: float, yaw: float) -> None:
    r, mb, z0 = g.rng, g.mb, SIDEWALK_Z
    n = max(1, int(round(frontage / r.uniform(6, 10))))
    unit = frontage / n
    shop_ids = []
    for i in range(n):
        off = -frontage / 2 + unit * (i + 0.5)
        p = front_c + lat * off
        name, kind = shop_name(g)
        bg_name = g.pick(SIGN_COLORS)
        bg = T.color(bg_name)
        fg = (250, 250, 250) if bg_name not in ("white", "yellow") else (30, 30, 30)
        if bg_name == "white":
            fg = tuple(T.color(g.pick(["red", "blue", "green", "black"])))
        front = g.cached(("storefront", bg_name, int(r.integers(3))),
                            lambda: T.storefront(r, 7.6, 3.2, tuple(int(v) for v in (np.asarray(bg) * 0.6 + 40))))
        sid = g.new("shop", name=name, color=bg_name, shop_type=kind, building=bid, facing=yaw)
        q = p + f * 0.06
        mb.face(q + np.array([0, 0, z0 + 0.2 + 1.6]), f, lat, (unit - 0.4) / 2, 1.6, front, sid, CLS["shop"])
        bw, bh = unit * 0.86, 0.95
        img = T.signboard(name.upper(), bg, fg, bw, bh, px_per_m=44)
        gid = g.new("signboard", name=name, color=bg_name, orientation="flat", mount="wall", shop=sid,
                       building=bid, facing=yaw, text_color=None)
        g.objects[sid - 1].attrs["signboard"] = gid
        q = p + f * 0.2
        mb.box(q[0], q[1], z0 + 3.45, yaw, bw, 0.4, bh, {"front": g.atlas.add(img), "all": g.atlas.solid(bg)},
               gid, CLS["signboard"], bottom=True)
        shop_ids.append(sid)
    g.objects[bid - 1].attrs["shops"] = shop_ids
    # blade signs stick out perpendicular to the facade, between shop fronts
    if r.random() < 0.45:
        for _ in range(int(r.integers(1, 3))):
            k = int(r.integers(0, n + 1))
            off = float(np.clip(-frontage / 2 + unit * k, -frontage / 2 + 0.6, frontage / 2 - 0.6))
            height = g.objects[bid - 1].attrs["height"]
            if height < 9:
                break
            word = g.pick(BLADE_WORDS)
            bg_name = g.pick(SIGN_COLORS)
            fg = (250, 250, 250) if bg_name not in ("white", "yellow") else (200, 30, 30)
            img = g.atlas.add(T.blade_sign(word, T.color(bg_name), fg, 0.9, 3.0))
            p = front_c + lat * off + f * 0.6
            oid = g.new("sign", name=word, color=bg_name, orientation="perpendicular", mount="wall",
                           parent=bid, facing=yaw)
            mb.box(p[0], p[1], z0 + 5.0, yaw + 90.0, 0.9, 0.16, 3.0,
                   {"front": img, "back": img, "all": g.atlas.solid(T.color(bg_name))}, oid, CLS["sign"],
                   bottom=True)


def wall_extras(g: CityBuilder, bid: int, front_c, f, lat, frontage: float, yaw: float) -> None:
    r, mb, z0 = g.rng, g.mb, SIDEWALK_Z
    if r.random() < 0.6:
        title, sub = g.pick(POSTER_TITLES)
        img = g.atlas.add(T.poster_art(r, title, sub, 1.4, 2.0))
        off = float(r.uniform(-0.3, 0.3) * frontage)
        p = front_c + lat * off + f * 0.04
        oid = g.new("poster", name=title, mount="wall", parent=bid, facing=yaw, text=f"{title} {sub}")
        mb.box(p[0], p[1], z0 + 1.0, yaw, 1.4, 0.06, 2.0, {"front": img, "all": g.atlas.solid((240, 240, 240))},
               oid, CLS["poster"])
    if r.random() < 0.4:
        word = g.pick([["EXIT"], ["PARKING"], ["NO", "PARKING"], ["OFFICE"], ["ENTRANCE"]])
        bg_name = g.pick(["blue", "green", "red", "white"])
        fg = (250, 250, 250) if bg_name != "white" else (30, 30, 30)
        img = g.atlas.add(T.text_sign(word, T.color(bg_name), fg, 1.6, 0.8))
        off = float(np.clip(r.uniform(-0.45, 0.45) * frontage, -frontage / 2 + 1, frontage / 2 - 1))
        p = front_c + lat * off + f * 0.05
        oid = g.new("sign", name=" ".join(word), color=bg_name, orientation="flat", mount="wall",
                       parent=bid, facing=yaw)
        mb.box(p[0], p[1], z0 + 2.6, yaw, 1.6, 0.08, 0.8, {"front": img, "all": g.atlas.solid(T.color(bg_name))},
               oid, CLS["sign"], bottom=True)
