"""citysim render speed, both renderers side by side, and their equivalence.

Speed: 640x480 RGB + depth + instance + semantic on the largest scene (4), the ray caster
(Open3D) and the raster renderer (OpenGL through moderngl; Mesa's llvmpipe on a CPU-only
machine) on the same fixed, deterministic poses (lattice positions, four yaws, pitches 0 / -30 /
-60 / -90), interleaved so that both see the same load. `--threads 1` (default) is one core each:
Open3D nthreads=1 and llvmpipe without rasteriser threads (LP_NUM_THREADS=0), numpy/BLAS on one
thread (set before numpy is imported); `--threads 0` leaves both their defaults (all cores).
Wall-clock and CPU-time medians (CPU time is the one-core cost when other processes share the
machine).

Equivalence: `--equivalence N` random poses over all six scenes (clear of surfaces), instance and
class ids, depth within 1 cm, RGB mean absolute difference, the oracle's visibility judgement
(>= 50 pixels) on every (pose, object seen by either) pair.

Usage: python bench/bench_render.py [--frames N] [--scene ID] [--seed S] [--threads T] [--equivalence N]
"""
from __future__ import annotations

import argparse
import os
import sys

_threads = 1
for _i, _a in enumerate(sys.argv):
    if _a == "--threads" and _i + 1 < len(sys.argv):
        _threads = int(sys.argv[_i + 1])
    elif _a.startswith("--threads="):
        _threads = int(_a.split("=", 1)[1])
if _threads == 1:
    for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(_v, "1")
    os.environ.setdefault("LP_NUM_THREADS", "0")  # llvmpipe: rasterise on the GL thread itself

import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from avos_core.types import Pose  # noqa: E402
from avos_plugins.citysim import raster  # noqa: E402
from avos_plugins.citysim.builder import build_city  # noqa: E402
from avos_plugins.citysim.render import Renderer  # noqa: E402
from avos_plugins.citysim.scenes import SCENES  # noqa: E402


def poses(city, n: int) -> list[Pose]:
    """Lattice poses outside every closed object (the simulator never flies inside one)."""
    scene = city.scene
    rng = np.random.default_rng(1234)
    out = []
    while len(out) < n:
        x = scene.x_min + scene.step_x * rng.integers(0, int((scene.x_max - scene.x_min) / scene.step_x) + 1)
        y = scene.y_min + scene.step_x * rng.integers(0, int((scene.y_max - scene.y_min) / scene.step_x) + 1)
        z = max(scene.z_min, 1.0) + scene.step_z * rng.integers(0, int((scene.z_max - max(scene.z_min, 1.0)) / scene.step_z) + 1)
        p = Pose(float(x), float(y), float(z), float(90 * rng.integers(4)), float(rng.choice([0, -30, -60, -90])))
        if not city.inside(p.position[None], roofs=True)[0]:
            out.append(p)
    return out


def timed(fn, pose) -> tuple[float, float]:
    t, c = time.perf_counter(), time.process_time()
    fn(pose)
    return time.perf_counter() - t, time.process_time() - c


def speed(a, city) -> dict:
    rc = Renderer(city, nthreads=a.threads)
    t0 = time.perf_counter()
    rs = raster.RasterRenderer(city, nthreads=a.threads)
    rs.render(Pose(0, 0, 10))  # context, shaders, vertex buffer and atlas upload
    setup_raster = time.perf_counter() - t0
    t0 = time.perf_counter()
    rc.render(Pose(0, 0, 10))  # BVH build
    setup_ray = time.perf_counter() - t0
    res = {k: {"wall": [], "cpu": [], "iwall": [], "icpu": []} for k in ("raycast", "raster")}
    for p in poses(city, a.frames):
        for name, r in (("raycast", rc), ("raster", rs)):
            w, c = timed(r.render, p)
            res[name]["wall"].append(w)
            res[name]["cpu"].append(c)
            w, c = timed(r.instance, p)
            res[name]["iwall"].append(w)
            res[name]["icpu"].append(c)
    res["raycast"]["setup"], res["raster"]["setup"] = setup_ray, setup_raster
    return res


def equivalence(n: int) -> tuple[dict, dict]:
    counts, per = [], {}
    scenes = list(SCENES)
    for k, scene in enumerate(scenes):
        m = n // len(scenes) + (1 if k < n % len(scenes) else 0)
        city = build_city(scene, 0)
        rc, rs = Renderer(city), raster.RasterRenderer(city)
        mine = [raster.compare(rc.render(p), rs.render(p), min_pixels=50) for p in raster.random_poses(city, m, seed=100 + k)]
        per[scene] = raster.summarise(mine)
        counts += mine
    return raster.summarise(counts), per


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    largest = max(SCENES.values(), key=lambda s: s.area_m2).scene_id
    ap.add_argument("--scene", default=largest)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--equivalence", type=int, default=200, help="random poses over the six scenes (0: skip)")
    a = ap.parse_args()
    why = raster.unavailable()
    if why:
        print(f"raster renderer unavailable: {why}")
        sys.exit(1)
    t0 = time.perf_counter()
    city = build_city(a.scene, a.seed)
    build_s = time.perf_counter() - t0
    s = city.scene
    gl = raster.info()
    print(f"scene {a.scene} (seed {a.seed}): {s.x_max - s.x_min:.0f} x {s.y_max - s.y_min:.0f} m = {s.area_m2:,.0f} m2, "
          f"z {s.z_min:g}..{s.z_max:g} m; {len(city.objects)} objects, {len(city.triangles):,} triangles, "
          f"atlas {city.atlas.shape[1]}x{city.atlas.shape[0]}; build {build_s:.2f} s; GL: {gl['GL_RENDERER']}, "
          f"{gl['GL_VERSION']}")
    res = speed(a, city)
    ms = lambda v: statistics.median(v) * 1000.0  # noqa: E731
    p90 = lambda v: float(np.percentile(v, 90)) * 1000.0  # noqa: E731
    rc, rs = res["raycast"], res["raster"]
    th = "one core each" if a.threads == 1 else ("default threads" if a.threads == 0 else f"{a.threads} threads")
    print(f"\n640x480 RGB + depth + instance + semantic, {a.frames} poses, {th}; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores")
    print("| figure | raycast | raster | raster faster by |")
    print("|---|---|---|---|")
    for label, key, f in (("frame, wall (median)", "wall", ms), ("frame, wall (p90)", "wall", p90),
                          ("frame, CPU (median)", "cpu", ms), ("instance only (oracle), wall", "iwall", ms),
                          ("instance only (oracle), CPU", "icpu", ms)):
        x, y = f(rc[key]), f(rs[key])
        print(f"| {label} | {x:.1f} ms | {y:.1f} ms | {x / y:.1f}x |")
    print(f"| first frame (BVH build / GL set-up and upload) | {rc['setup'] * 1000:.0f} ms | {rs['setup'] * 1000:.0f} ms | |")
    print(f"| frames/s (wall median) | {1000 / ms(rc['wall']):.1f} | {1000 / ms(rs['wall']):.1f} | |")
    ratio = ms(rc["wall"]) / ms(rs["wall"])
    print(f"target: raster >= 4x faster than raycast on the largest scene: {'met' if ratio >= 4 else 'NOT met'} ({ratio:.1f}x)")
    if a.equivalence:
        tot, per = equivalence(a.equivalence)
        print(f"\nequivalence, {tot['frames']} random poses over the six scenes (raster vs raycast):")
        print("| scenes | frames | instance ids equal | class ids equal | depth within 1 cm | RGB MAD (0-255) | "
              "visibility judgement equal (pairs) |")
        print("|---|---|---|---|---|---|---|")
        for name, r in list(per.items()) + [("all", tot)]:
            print(f"| {name} | {r['frames']} | {r['inst_equal_pct']:.3f} % | {r['sem_equal_pct']:.3f} % | "
                  f"{r['depth_1cm_pct']:.3f} % | {r['rgb_mad']:.3f} | {r['visibility_agree_pct']:.2f} % ({r['visibility_pairs']}) |")
        ok = (tot["inst_equal_pct"] >= 99.5 and tot["depth_1cm_pct"] >= 99.0 and tot["visibility_agree_pct"] >= 99.5)
        print(f"targets (ids >= 99.5 %, depth >= 99 %, visibility >= 99.5 %): {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
