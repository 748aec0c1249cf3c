"""Look at citysim: `python -m avos_plugins.citysim views|render|target|objects ...` (see --help).

views   PNGs of every scene (or --scene) from several altitudes, plus RGB / semantic / depth strips
render  one frame at --pose x,y,z,yaw,pitch (ENU metres and degrees)
target  the close-up target image of an object (--id)
objects the objects of a city as JSON lines (id, class, name, colour, centre, attrs)
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from avos_core.errors import AvosError
from avos_core.images import write_png


def _write(path: Path, rgb: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_png(path, rgb)
    print(path)


def _palette(n: int) -> np.ndarray:
    pal = np.random.default_rng(3).integers(40, 255, (n + 1, 3)).astype(np.uint8)
    pal[-1] = 0  # -1 (sky) indexes the last row
    return pal


def main(argv: list[str] | None = None) -> int:
    from avos_core.types import Intrinsics, Pose
    from avos_plugins.citysim.builder import build_city
    from avos_plugins.citysim.city import VOCABULARY
    from avos_plugins.citysim.render import Renderer, target_image
    from avos_plugins.citysim.scenes import SCENES

    ap = argparse.ArgumentParser(prog="python -m avos_plugins.citysim", description=__doc__.splitlines()[0])
    ap.add_argument("command", choices=["views", "render", "target", "objects"])
    ap.add_argument("--scene", default=None, help=f"scene id ({', '.join(SCENES)}); views: all when omitted")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pose", default="0,0,20,0,-45", help="render: x,y,z,yaw,pitch")
    ap.add_argument("--id", type=int, default=None, help="target: object id")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--out", default="outputs/citysim", help="output directory")
    a = ap.parse_args(argv)
    try:
        out = Path(a.out)
        intr = Intrinsics().scaled(a.width, a.height)
        if a.command == "views":
            for sid in ([a.scene] if a.scene else list(SCENES)):
                city = build_city(sid, a.seed)
                r = Renderer(city, intr)
                s = city.scene
                cross = [o for o in city.objects if o.attrs.get("axis") == "crossing" and o.attrs["in_bounds"]]
                cx, cy = (float(cross[0].center[0]), float(cross[0].center[1])) if cross else (0.0, 0.0)
                for z in sorted({min(max(z, s.z_min + 1), s.z_max) for z in (10.0, 20.0, 40.0)}):
                    rgb, depth, _, sem = r.render(Pose(cx, cy, z, 35.0, -40.0))
                    _write(out / f"scene{sid}_z{z:g}.png", rgb)
                    d = (255 * (1 - np.clip(depth / 100.0, 0, 1))).astype(np.uint8)
                    strip = np.concatenate([rgb, _palette(len(VOCABULARY))[sem], np.repeat(d[..., None], 3, 2)], 1)
                    _write(out / f"scene{sid}_z{z:g}_channels.png", strip)
                _write(out / f"scene{sid}_top.png", r.render(Pose(0.0, 0.0, s.z_max, 90.0, -90.0))[0])
        elif a.command == "render":
            if not a.scene:
                raise AvosError("render needs --scene")
            try:
                x, y, z, yaw, pitch = (float(v) for v in a.pose.split(","))
            except ValueError:
                raise AvosError(f"--pose {a.pose!r}: expected x,y,z,yaw,pitch") from None
            rgb = Renderer(build_city(a.scene, a.seed), intr).render(Pose(x, y, z, yaw, pitch))[0]
            _write(out / f"scene{a.scene}_{a.pose.replace(',', '_')}.png", rgb)
        elif a.command == "target":
            if not a.scene or a.id is None:
                raise AvosError("target needs --scene and --id (ids: python -m avos_plugins.citysim objects --scene N)")
            city = build_city(a.scene, a.seed)
            _write(out / f"scene{a.scene}_target{a.id}.png", target_image(city, city.object(a.id).id, a.width, a.height))
        else:
            if not a.scene:
                raise AvosError("objects needs --scene")
            for o in build_city(a.scene, a.seed).objects:
                print(json.dumps({"id": o.id, "cls": o.cls, "name": o.name, "color": o.color,
                                  "center": [round(float(v), 2) for v in o.center], "attrs": o.attrs}, default=str))
    except (AvosError, KeyError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
