"""What fills one block of the road grid: its sidewalk slab and street furniture, then buildings along
its edges (with a courtyard), a parking block (a lawn strip and a marked lot) or a park.

Each function here places the parts of an area and leaves the parts themselves to `buildings`,
`vehicles`, `furniture` and `signs`.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Optional

from avos_plugins.citysim import buildings, furniture, signs, vehicles
from avos_plugins.citysim.city import CLS, SIDEWALK_Z

if TYPE_CHECKING:
    from avos_plugins.citysim.builder import CityBuilder


def block(g: CityBuilder, b, kind: str) -> None:
    x0, y0, x1, y1 = b
    mb, tex, z = g.mb, g.tex, SIDEWALK_Z
    sid = g.new("sidewalk", color="grey")
    mb.box((x0 + x1) / 2, (y0 + y1) / 2, 0.0, 0.0, y1 - y0, x1 - x0, z,
           {"top": tex["paving"], "all": tex["kerb"]}, sid, CLS["sidewalk"],
           rep={"top": ((y1 - y0) / 2.0, (x1 - x0) / 2.0)})
    sw = 3.5
    inner = (x0 + sw, y0 + sw, x1 - sw, y1 - sw)
    furniture.street_furniture(g, b, kind)
    if kind == "buildings":
        building_block(g, inner)
    elif kind == "parking":
        parking_block(g, inner)
    else:
        park_block(g, inner)


def building_block(g: CityBuilder, inner) -> None:
    r = g.rng
    x0, y0, x1, y1 = inner
    W, H = x1 - x0, y1 - y0
    d = float(min(r.uniform(12, 20), W / 2.4, H / 2.4))
    if d < 6:
        buildings.building(g, (x0, y0, x1, y1), -90.0)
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
                buildings.building(g, lot, yaw)
            p += w
    cx0, cy0, cx1, cy1 = x0 + d + 2, y0 + d + 2, x1 - d - 2, y1 - d - 2
    if cx1 - cx0 > 14 and cy1 - cy0 > 14:
        if r.random() < 0.6:
            parking_lot(g, (cx0, cy0, cx1, cy1))
        else:
            if r.random() < 0.5:
                furniture.garbage_station(g, cx0 + 3.0, cy0 + 2.0, 90.0)
            if r.random() < 0.8 and g.try_take((cx0 + cx1) / 2, (cy0 + cy1) / 2, 3.0, 3.0):
                furniture.pavilion(g, (cx0 + cx1) / 2, (cy0 + cy1) / 2, SIDEWALK_Z + 0.02)
            lawn_area(g, (cx0, cy0, cx1, cy1), trees=True)


def parking_block(g: CityBuilder, inner) -> None:
    r = g.rng
    x0, y0, x1, y1 = inner
    # a lawn strip with trees on one side ("the lawn parking lot"), the lot on the rest
    if (x1 - x0) > (y1 - y0):
        split = x0 + float(r.uniform(6, 9))
        if r.random() < 0.8:
            furniture.garbage_station(g, (x0 + split) / 2, y1 - 3.0, 0.0)
        if r.random() < 0.5 and g.try_take((x0 + split) / 2, y0 + 4.0, 3.0, 3.0):
            furniture.pavilion(g, (x0 + split) / 2, y0 + 4.0, SIDEWALK_Z + 0.02)
        lawn_area(g, (x0, y0, split, y1), trees=True)
        lot = (split + 1, y0, x1, y1)
    else:
        split = y0 + float(r.uniform(6, 9))
        if r.random() < 0.8:
            furniture.garbage_station(g, x1 - 3.0, (y0 + split) / 2, 90.0)
        if r.random() < 0.5 and g.try_take(x0 + 4.0, (y0 + split) / 2, 3.0, 3.0):
            furniture.pavilion(g, x0 + 4.0, (y0 + split) / 2, SIDEWALK_Z + 0.02)
        lawn_area(g, (x0, y0, x1, split), trees=True)
        lot = (x0, split + 1, x1, y1)
    parking_lot(g, lot, lawn=True)
    lx0, ly0, lx1, ly1 = lot
    for _ in range(int(r.integers(1, 3))):
        if ly0 > y0 + 1:  # "the white box beside the lawn parking lot": on the lawn strip's edge
            furniture.cabinet(g, float(r.uniform(lx0 + 1, lx1 - 1)), ly0 - 0.6, 90.0)
        else:
            furniture.cabinet(g, lx0 - 0.6, float(r.uniform(ly0 + 1, ly1 - 1)), 0.0)


def parking_lot(g: CityBuilder, rect, lawn: bool = False) -> int:
    r, mb, tex = g.rng, g.mb, g.tex
    x0, y0, x1, y1 = rect
    z = SIDEWALK_Z + 0.01
    lid = g.new("parking lot", color="grey", lawn=lawn)
    mb.ground(x0, y0, x1, y1, z, tex["lot"], lid, CLS["parking lot"], (4.0, 4.0))
    g.take(x0, y0, x1, y1)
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
            cls = g.pick(["car"] * 14 + ["jeep"] * 3 + ["police car"] * 2)
            vid = vehicles.vehicle(g, cls, cx, cy, z, nose, parked="parking lot", lot=lid, row=ri, bay=k)
            ids.append(vid)
        for k, vid in enumerate(ids):
            if vid is None:
                continue
            left = ids[k - 1] if k > 0 else None
            right = ids[k + 1] if k + 1 < nb else None
            g.objects[vid - 1].attrs["neighbours"] = [left, right]
        row_ids.append(ids)
    g.objects[lid - 1].attrs["rows"] = row_ids
    # the P sign at the lot's corner
    sx, sy = (x0 + 0.6, y0 + 0.6)
    signs.signpost(g, sx, sy, z, ["PARKING"], "blue", symbol="P", facing=-135.0, parent=lid)
    return lid


def lawn_area(g: CityBuilder, rect, trees: bool = True) -> int:
    r, mb = g.rng, g.mb
    x0, y0, x1, y1 = rect
    z = SIDEWALK_Z + 0.02
    lid = g.new("lawn", color="green")
    mb.ground(x0, y0, x1, y1, z, g.tex["grass"], lid, CLS["lawn"], (4.0, 4.0))
    if trees:
        area = (x1 - x0) * (y1 - y0)
        for _ in range(int(area / 60)):
            tx, ty = float(r.uniform(x0 + 1.5, x1 - 1.5)), float(r.uniform(y0 + 1.5, y1 - 1.5))
            if g.try_take(tx, ty, 1.0, 1.0):
                furniture.tree(g, tx, ty, z)
    return lid


def park_block(g: CityBuilder, inner) -> None:
    r, mb = g.rng, g.mb
    x0, y0, x1, y1 = inner
    if x1 - x0 < 16 or y1 - y0 < 16:
        lawn_area(g, inner, trees=True)
        return
    z = SIDEWALK_Z + 0.02
    lid = g.new("lawn", color="green", park=True)
    mb.ground(x0, y0, x1, y1, z, g.tex["grass"], lid, CLS["lawn"], (4.0, 4.0))
    cx, cy = float(r.uniform(x0 + 0.35 * (x1 - x0), x1 - 0.35 * (x1 - x0))), float(r.uniform(y0 + 0.35 * (y1 - y0), y1 - 0.35 * (y1 - y0)))
    pid = g.new("sidewalk", color="beige", path=True)
    mb.ground(x0, cy - 1.5, x1, cy + 1.5, z + 0.01, g.tex["plaza"], pid, CLS["sidewalk"], (2.0, 2.0))
    mb.ground(cx - 1.5, y0, cx + 1.5, y1, z + 0.012, g.tex["plaza"], pid, CLS["sidewalk"], (2.0, 2.0))
    g.take(x0, cy - 1.5, x1, cy + 1.5)
    g.take(cx - 1.5, y0, cx + 1.5, y1)
    # pavilion on a plaza near the crossing of the paths
    for _ in range(int(r.integers(1, 4))):
        px = float(r.uniform(x0 + 4, x1 - 4))
        py = float(r.uniform(y0 + 4, y1 - 4))
        if g.try_take(px, py, 3.0, 3.0):
            furniture.pavilion(g, px, py, z)
    for _ in range(int(r.integers(2, 5))):
        bx = float(r.uniform(x0 + 2, x1 - 2))
        if g.try_take(bx - 0.0, cy + 2.2, 1.0, 0.4):
            furniture.bench(g, bx, cy + 2.2, z, -90.0)
        by = float(r.uniform(y0 + 2, y1 - 2))
        if g.try_take(cx + 2.2, by, 0.4, 1.0):
            furniture.bench(g, cx + 2.2, by, z, 180.0)
    if r.random() < 0.7:
        furniture.garbage_station(g, cx - 4.5, cy - 4.5, 45.0)
    if r.random() < 0.7:
        signs.billboard_standalone(g, x0 + 5, y1 - 3, z, -45.0)
    if r.random() < 0.6:
        signs.poster_stand(g, cx + 2.5, cy - 2.5, z)
    for _ in range(int((x1 - x0) * (y1 - y0) / 70)):
        tx, ty = float(r.uniform(x0 + 1.5, x1 - 1.5)), float(r.uniform(y0 + 1.5, y1 - 1.5))
        if g.try_take(tx, ty, 1.2, 1.2):
            furniture.tree(g, tx, ty, z)
    furniture.railing_rect(g, inner, z)
