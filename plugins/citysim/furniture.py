"""Street furniture and facilities: what stands along the sidewalks (lights, trees, hydrants, benches,
vending machines, cabinets, bus stations, garbage stations, railings) and in parks (pavilions).

`street_furniture` walks the sidewalks of a block and places them; the other functions each make
one object where they are told, taking its footprint when it must not overlap others.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Optional

import numpy as np

from avos_plugins.citysim import signs
from avos_plugins.citysim import textures as T
from avos_plugins.citysim.catalog import POSTER_TITLES
from avos_plugins.citysim.city import CLS, SIDEWALK_Z

if TYPE_CHECKING:
    from avos_plugins.citysim.builder import CityBuilder


def tree(g: CityBuilder, x: float, y: float, z: float, street: bool = False) -> int:
    r, mb = g.rng, g.mb
    tid = g.new("tree", color="green")
    h = float(r.uniform(6, 8)) if street else float(r.uniform(5, 9))
    rad = float(r.uniform(1.1, 1.7)) if street else float(r.uniform(1.6, 3.0))
    low = 0.55 if street else 0.35
    mb.prism(x, y, z, z + h * (low + 0.1), 0.18, g.tex["bark"], tid, CLS["tree"], sides=5, top=False)
    mb.blob(x, y, z + h * low, z + h, rad, g.pick(g.tex["leaves"]), tid, CLS["tree"], rng=r)
    return tid


def pavilion(g: CityBuilder, x: float, y: float, z: float) -> int:
    r, mb = g.rng, g.mb
    cname = g.pick(["white", "red", "green", "brown"])
    col = T.COLORS[cname]
    pid = g.new("pavilion", color=cname)
    for sx in (-1, 1):
        for sy in (-1, 1):
            mb.prism(x + sx * 2.2, y + sy * 2.2, z, z + 2.8, 0.15, g.atlas.solid(col), pid, CLS["pavilion"], sides=6)
    roof_col = tuple(int(v * 0.75) for v in col) if cname != "white" else (200, 60, 50)
    mb.box(x, y, z + 2.8, 0.0, 5.2, 5.2, 0.25, g.atlas.solid(col), pid, CLS["pavilion"], bottom=True)
    mb.disc(x, y, z + 3.05, 3.9, g.atlas.solid(roof_col), pid, CLS["pavilion"], sides=4, apex=1.8)
    mb.box(x, y, z, 0.0, 1.6, 0.6, 0.45, g.atlas.solid((150, 110, 70)), pid, CLS["pavilion"])
    if r.random() < 0.5:  # "green trash cans inside the white pavilion"
        bins = g.atlas.solid(T.COLORS["green"])
        mb.prism(x + 1.4, y - 1.4, z, z + 1.0, 0.3, bins, pid, CLS["pavilion"], sides=6)
        g.objects[pid - 1].attrs["bins_inside"] = "green"
    return pid


def bench(g: CityBuilder, x: float, y: float, z: float, yaw: float) -> int:
    mb = g.mb
    cname = g.pick(["brown", "green", "grey"])
    col = g.atlas.solid(T.COLORS[cname])
    bid = g.new("bench", color=cname, facing=yaw)
    f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
    mb.box(x, y, z + 0.42, yaw, 1.8, 0.5, 0.08, col, bid, CLS["bench"], bottom=True)
    b = np.array([x, y, 0]) - f * 0.25
    mb.box(b[0], b[1], z + 0.5, yaw, 1.8, 0.06, 0.45, col, bid, CLS["bench"])
    lat = np.array([-f[1], f[0], 0.0])
    for s_ in (-1, 1):
        p = np.array([x, y, 0]) + lat * s_ * 0.8
        mb.box(p[0], p[1], z, yaw, 0.08, 0.45, 0.42, g.tex["metal"], bid, CLS["bench"])
    return bid


def garbage_station(g: CityBuilder, x: float, y: float, yaw: float) -> Optional[int]:
    if not g.try_take(x, y, 1.9, 1.9):
        return None
    r, mb = g.rng, g.mb
    z = SIDEWALK_Z
    palette = [("green", T.COLORS["green"]), ("blue", T.COLORS["blue"]), ("grey", (110, 110, 110)),
               ("red", T.COLORS["red"])]
    n = int(r.integers(2, 5))
    bins = [palette[int(i)] for i in r.permutation(4)[:n]]
    roof_name = g.pick(["white", "grey", "green", "blue"])
    gid = g.new("garbage station", color=roof_name, bins=[b[0] for b in bins], facing=yaw)
    wall = g.atlas.solid((190, 190, 186))
    f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
    lat = np.array([-f[1], f[0], 0.0])
    c = np.array([x, y, 0.0])
    # a row of coloured bins under a canopy over the back half: lids stay visible from the air
    bw = 3.0 / n
    for k, (_, col) in enumerate(bins):
        p = c + lat * (-1.5 + bw * (k + 0.5)) + f * 0.05
        mb.box(p[0], p[1], z, yaw, bw * 0.85, 1.0, 1.15, {"top": g.atlas.solid(tuple(int(v * 0.8) for v in col)),
                                                         "all": g.atlas.solid(col)}, gid, CLS["garbage station"])
    back = c - f * 0.7
    mb.box(back[0], back[1], z, yaw, 3.4, 0.12, 2.3, wall, gid, CLS["garbage station"])
    for s_ in (-1, 1):
        p = c + lat * s_ * 1.7 - f * 0.2
        mb.box(p[0], p[1], z, yaw, 0.1, 1.1, 2.3, wall, gid, CLS["garbage station"])
    roof = c - f * 0.35
    mb.box(roof[0], roof[1], z + 2.3, yaw, 3.6, 0.9, 0.12, g.atlas.solid(T.COLORS[roof_name]), gid,
           CLS["garbage station"], bottom=True)
    return gid


def cabinet(g: CityBuilder, x: float, y: float, yaw: float) -> Optional[int]:
    if not g.try_take(x, y, 0.8, 0.6):
        return None
    cname = g.pick(["white", "grey", "green", "silver"])
    col = T.COLORS[cname]
    oid = g.new("cabinet", color=cname, facing=yaw)
    front = g.cached(("cabinet", cname), lambda: T.cabinet_front(g.rng, col))
    g.mb.box(x, y, SIDEWALK_Z, yaw, 1.2, 0.6, 1.4, {"front": front, "back": front, "all": g.atlas.solid(col)},
                oid, CLS["cabinet"])
    return oid


def vending(g: CityBuilder, x: float, y: float, yaw: float) -> Optional[int]:
    if not g.try_take(x, y, 0.7, 0.7):
        return None
    cname = g.pick(["red", "blue", "white", "green"])
    col = T.COLORS[cname]
    oid = g.new("vending machine", color=cname, facing=yaw)
    front = g.cached(("vending", cname, int(g.rng.integers(2))), lambda: T.vending_front(g.rng, col))
    g.mb.box(x, y, SIDEWALK_Z, yaw, 1.0, 0.8, 1.9, {"front": front, "all": g.atlas.solid(col)},
                oid, CLS["vending machine"])
    return oid


def hydrant(g: CityBuilder, x: float, y: float) -> Optional[int]:
    if not g.try_take(x, y, 0.3, 0.3):
        return None
    cname = g.pick(["red"] * 4 + ["yellow"])
    col = g.atlas.solid(T.COLORS[cname])
    oid = g.new("fire hydrant", color=cname)
    z = SIDEWALK_Z
    g.mb.prism(x, y, z, z + 0.65, 0.16, col, oid, CLS["fire hydrant"], sides=8)
    g.mb.disc(x, y, z + 0.65, 0.2, col, oid, CLS["fire hydrant"], sides=8, apex=0.15)
    g.mb.box(x, y, z + 0.35, 0.0, 0.5, 0.12, 0.12, col, oid, CLS["fire hydrant"], bottom=True)
    return oid


def bus_station(g: CityBuilder, x: float, y: float, yaw: float) -> int:
    r, mb = g.rng, g.mb
    z = SIDEWALK_Z
    f = np.array([math.cos(math.radians(yaw)), math.sin(math.radians(yaw)), 0.0])
    lat = np.array([-f[1], f[0], 0.0])
    roof_name = g.pick(["blue", "green", "red", "silver"])
    oid = g.new("bus station", color=roof_name, facing=yaw)
    title, _ = g.pick(POSTER_TITLES)
    panel = g.atlas.add(T.shelter_panel(r, title))
    glass = g.atlas.solid((150, 178, 190))
    back = np.array([x, y, 0]) - f * 0.8
    mb.box(back[0], back[1], z, yaw, 5.6, 0.08, 2.3, {"front": panel, "back": panel, "all": glass}, oid, CLS["bus station"])
    for s_ in (-1, 1):
        p = np.array([x, y, 0]) + lat * s_ * 2.8
        mb.box(p[0], p[1], z, yaw, 0.08, 1.6, 2.3, glass, oid, CLS["bus station"])
        q = np.array([x, y, 0]) + lat * s_ * 2.8 + f * 0.75
        mb.prism(q[0], q[1], z, z + 2.5, 0.07, g.tex["metal"], oid, CLS["bus station"], sides=4)
    mb.box(x, y, z + 2.5, yaw, 6.2, 2.0, 0.15, g.atlas.solid(T.COLORS[roof_name]), oid, CLS["bus station"], bottom=True)
    seat = np.array([x, y, 0]) - f * 0.5
    mb.box(seat[0], seat[1], z + 0.45, yaw, 3.0, 0.45, 0.08, g.tex["metal"], oid, CLS["bus station"], bottom=True)
    sp = np.array([x, y, 0]) + lat * 3.8 + f * 0.6
    signs.signpost(g, sp[0], sp[1], z, ["BUS STOP"], "blue", symbol="BUS", facing=yaw, parent=oid)
    return oid


def street_light(g: CityBuilder, x: float, y: float, z: float, toward: np.ndarray, poster: bool) -> Optional[int]:
    if not g.try_take(x, y, 0.3, 0.3):
        return None
    mb = g.mb
    pid = g.new("pole", color="grey", carries="light")
    mb.prism(x, y, z, z + 7.5, 0.1, g.tex["metal"], pid, CLS["pole"], sides=6)
    h = np.array([x, y, 0]) + toward * 1.0
    mb.box(h[0], h[1], z + 7.3, math.degrees(math.atan2(toward[1], toward[0])), 0.3, 2.0, 0.2, g.tex["metal"], pid,
           CLS["pole"], bottom=True)
    if poster:
        title, sub = g.pick(POSTER_TITLES)
        img = g.atlas.add(T.poster_art(g.rng, title, sub, 0.8, 1.6))
        yaw = math.degrees(math.atan2(toward[1], toward[0])) + 90.0
        oid = g.new("poster", name=title, mount="pole", pole=pid, facing=yaw, text=f"{title} {sub}")
        mb.box(x, y, z + 2.6, yaw, 0.8, 0.22, 1.6, {"front": img, "back": img, "all": g.tex["metal"]}, oid,
               CLS["poster"], bottom=True)
    return pid


def railing_run(g: CityBuilder, p0: np.ndarray, p1: np.ndarray, z: float, color_name: str) -> int:
    mb = g.mb
    col = g.atlas.solid(T.COLORS[color_name])
    rid = g.new("railing", color=color_name)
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


def railing_rect(g: CityBuilder, inner, z: float) -> None:
    r = g.rng
    x0, y0, x1, y1 = inner
    cname = g.pick(["white", "green", "black", "grey"])
    corners = [np.array(p, float) for p in ((x0 + 0.3, y0 + 0.3), (x1 - 0.3, y0 + 0.3), (x1 - 0.3, y1 - 0.3), (x0 + 0.3, y1 - 0.3))]
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        if r.random() < 0.75:
            # leave an opening in the middle for the path
            m1, m2 = a + 0.42 * (b - a), a + 0.58 * (b - a)
            railing_run(g, a, m1, z, cname)
            railing_run(g, m2, b, z, cname)


def street_furniture(g: CityBuilder, b, kind: str) -> None:
    """Trees, lights, hydrants, benches, vending machines, cabinets, bus stations on the sidewalk."""
    r = g.rng
    x0, y0, x1, y1 = b
    z = SIDEWALK_Z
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
                street_light(g, p[0], p[1], z, outward, poster=bool(r.random() < 0.15))
                next_light += light_every
                t += 1.5
                continue
            roll = r.random()
            if roll < 0.16 and kind != "park":  # sparse and slim: street trees must not hide every signboard
                if g.try_take(p[0], p[1], 1.0, 1.0):
                    tree(g, p[0], p[1], z, street=True)
            elif roll < 0.34:
                hydrant(g, p[0], p[1])
            elif roll < 0.38:
                q = p + inward * 0.4
                if g.try_take(q[0], q[1], 1.0, 1.0):
                    bench(g, q[0], q[1], z, out_yaw)
            elif roll < 0.42:
                q = p + inward * 0.8
                vending(g, q[0], q[1], out_yaw)
            elif roll < 0.45:
                cabinet(g, p[0], p[1], out_yaw)
            elif roll < 0.48 and L > 30:
                q = p + inward * 0.3
                if g.try_take(q[0], q[1], 3.8, 3.8):
                    bus_station(g, q[0], q[1], out_yaw)
                    t += 6.0
            elif roll < 0.50:
                signs.poster_stand(g, p[0], p[1], z)
            elif roll < 0.52:
                q = p + inward * 1.1
                if garbage_station(g, q[0], q[1], out_yaw):
                    t += 2.0
            elif roll < 0.535:
                q = p + inward * 0.8
                signs.billboard_standalone(g, q[0], q[1], z, out_yaw, on_poles=True)
            t += float(r.uniform(2.5, 5.0))
    if r.random() < 0.3:  # kerb railing along one edge
        a, e, inward, _ = edges[int(r.integers(4))]
        d = e - a
        railing_run(g, a + 0.25 * d - inward * 0.9, a + 0.6 * d - inward * 0.9, z, g.pick(["white", "grey"]))
