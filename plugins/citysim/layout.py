"""The plan of a city: a road grid over the generated area, the blocks between its roads and what
kind each block is (buildings, parking or park), the road surfaces and the vehicles on them.

This is the only module that sees the whole city at once; each block is then filled by
`avos_plugins.citysim.blocks` without knowing about the others.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from avos_plugins.citysim import blocks, vehicles
from avos_plugins.citysim.city import CLS

if TYPE_CHECKING:
    from avos_plugins.citysim.builder import CityBuilder


@dataclass
class Streets:
    """The road grid: centre lines of the north-south roads (`xs`) and east-west roads (`ys`), and their widths."""

    xs: list[float]
    ys: list[float]
    rw_x: dict[float, float]
    rw_y: dict[float, float]

    def block_rects(self, ext) -> list[tuple[float, float, float, float]]:
        """(x0, y0, x1, y1) of every block between the roads (the extent's edges bound the outer ones)."""
        X0, Y0, X1, Y1 = ext
        bx = [X0] + self.xs + [X1]
        by = [Y0] + self.ys + [Y1]
        rects = []
        for i in range(len(bx) - 1):
            for j in range(len(by) - 1):
                x0 = bx[i] + (self.rw_x[bx[i]] / 2 if bx[i] in self.rw_x else 0)
                x1 = bx[i + 1] - (self.rw_x[bx[i + 1]] / 2 if bx[i + 1] in self.rw_x else 0)
                y0 = by[j] + (self.rw_y[by[j]] / 2 if by[j] in self.rw_y else 0)
                y1 = by[j + 1] - (self.rw_y[by[j + 1]] / 2 if by[j + 1] in self.rw_y else 0)
                if x1 - x0 > 12 and y1 - y0 > 12:
                    rects.append((x0, y0, x1, y1))
        return rects


def generate(g: CityBuilder) -> None:
    """The procedural city of `g.spec`: roads, blocks, then the vehicles along the kerbs."""
    X0, Y0, X1, Y1 = g.ext
    streets = plan_streets(g, X0, Y0, X1, Y1)
    # the fields around the city are the renderer's analytic plane z = GROUND_Z (no triangles):
    # one huge quad would overlap every BVH node and slow down every ray
    g.outskirts = g.new("lawn", name="outskirts", color="green", outskirts=True)
    roads(g, streets)
    rects = streets.block_rects(g.ext)
    for b, k in zip(rects, block_kinds(g, rects)):
        blocks.block(g, b, k)
    roadside_vehicles(g, streets)


def plan_streets(g: CityBuilder, X0: float, Y0: float, X1: float, Y1: float) -> Streets:
    """Road centre lines spaced by the spec's block sizes; three roads in ten are wide (14 m, else 10 m)."""
    r = g.rng
    xs = road_lines(g, X0, X1)
    ys = road_lines(g, Y0, Y1)
    rw_x = {x: (14.0 if r.random() < 0.3 else 10.0) for x in xs}
    rw_y = {y: (14.0 if r.random() < 0.3 else 10.0) for y in ys}
    return Streets(xs, ys, rw_x, rw_y)


def road_lines(g: CityBuilder, lo: float, hi: float) -> list[float]:
    s, r = g.spec, g.rng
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


def block_kinds(g: CityBuilder, rects) -> list[str]:
    """Kinds by the spec's weights, with at least one parking and one park block when allowed."""
    s, r = g.spec, g.rng
    names = ("buildings", "parking", "park")
    w = np.asarray(s.kinds, float) / sum(s.kinds)
    kinds = [names[int(r.choice(3, p=w))] for _ in rects]
    inside = [i for i, (x0, y0, x1, y1) in enumerate(rects)
              if x1 > -s.x_half and x0 < s.x_half and y1 > -s.y_half and y0 < s.y_half]
    order = [inside[int(k)] for k in r.permutation(len(inside))]
    for kind, weight in zip(("parking", "park"), w[1:]):
        if weight > 0 and not any(kinds[i] == kind for i in inside) and len(order) > 2:
            kinds[order.pop()] = kind
    return kinds


def roads(g: CityBuilder, streets: Streets) -> None:
    """Road segments between crossings (with zebra crossings at their ends) and the crossings themselves."""
    X0, Y0, X1, Y1 = g.ext
    mb, tex = g.mb, g.tex
    xs, ys, rw_x, rw_y = streets.xs, streets.ys, streets.rw_x, streets.rw_y
    cross_y = [Y0] + ys + [Y1]
    for x in xs:
        w = rw_x[x]
        for a, b in zip(cross_y[:-1], cross_y[1:]):
            a2 = a + (rw_y[a] / 2 if a in rw_y else 0)
            b2 = b - (rw_y[b] / 2 if b in rw_y else 0)
            rid = g.new("road", name=None, color="grey", axis="north-south")
            mb.ground(x - w / 2, a2, x + w / 2, b2, 0.0, g.road_tex[w], rid, CLS["road"], (w, 8.0))
            for yy, sgn in ((a2, 1), (b2, -1)):
                if yy in (Y0, Y1):
                    continue
                y_lo, y_hi = sorted((yy, yy + sgn * 3.0))
                mb.ground(x - w / 2 + 0.5, y_lo, x + w / 2 - 0.5, y_hi, 0.01, tex["crossing"], rid, CLS["road"], (1.0, 3.0))
    cross_x = [X0] + xs + [X1]
    for y in ys:
        w = rw_y[y]
        for a, b in zip(cross_x[:-1], cross_x[1:]):
            a2 = a + (rw_x[a] / 2 if a in rw_x else 0)
            b2 = b - (rw_x[b] / 2 if b in rw_x else 0)
            rid = g.new("road", name=None, color="grey", axis="east-west")
            mb.ground(a2, y - w / 2, b2, y + w / 2, 0.0, g.road_tex[w], rid, CLS["road"], (w, 8.0), yaw=90)
            for xx, sgn in ((a2, 1), (b2, -1)):
                if xx in (X0, X1):
                    continue
                x_lo, x_hi = sorted((xx, xx + sgn * 3.0))
                mb.ground(x_lo, y - w / 2 + 0.5, x_hi, y + w / 2 - 0.5, 0.01, tex["crossing"], rid, CLS["road"],
                          (1.0, 3.0), yaw=90)
    for x in xs:
        for y in ys:
            rid = g.new("road", color="grey", axis="crossing")
            wx, wy = rw_x[x], rw_y[y]
            mb.ground(x - wx / 2, y - wy / 2, x + wx / 2, y + wy / 2, 0.0, tex["asphalt"], rid, CLS["road"], (4.0, 4.0))


def roadside_vehicles(g: CityBuilder, streets: Streets) -> None:
    """Vehicles parked along the kerbs and standing in the lanes."""
    r = g.rng
    X0, Y0, X1, Y1 = g.ext
    xs, ys, rw_x, rw_y = streets.xs, streets.ys, streets.rw_x, streets.rw_y
    for x in xs:
        w = rw_x[x]
        for y in np.arange(Y0 + 10, Y1 - 10, 9.0):
            if any(abs(y - yy) < rw_y[yy] / 2 + 8 for yy in ys) or r.random() > 0.22:
                continue
            side = g.pick([-1, 1])
            cls = g.pick(["car"] * 8 + ["truck"] * 4 + ["police car"] * 1 + ["jeep"] * 2)
            cx = x + side * (w / 2 - 1.8)
            vehicles.vehicle(g, cls, cx, float(y), 0.0, 90.0 if side > 0 else -90.0, parked="roadside")
    for y in ys:
        w = rw_y[y]
        for x in np.arange(X0 + 10, X1 - 10, 9.0):
            if any(abs(x - xx) < rw_x[xx] / 2 + 8 for xx in xs) or r.random() > 0.22:
                continue
            side = g.pick([-1, 1])
            cls = g.pick(["car"] * 8 + ["truck"] * 4 + ["police car"] * 1 + ["jeep"] * 2)
            cy = y + side * (w / 2 - 1.8)
            vehicles.vehicle(g, cls, float(x), cy, 0.0, 180.0 if side > 0 else 0.0, parked="roadside")
