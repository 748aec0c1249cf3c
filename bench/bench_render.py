"""citysim render speed: median frames/s of 640x480 RGB + depth + segmentation on the largest scene.

One core: Open3D's ray caster runs with nthreads=1 and numpy/BLAS are limited to one thread
(set before numpy is imported). Poses are a fixed, deterministic sample over the scene's flight
volume (lattice positions, four yaws, pitches 0 / -30 / -60 / -90), so runs compare.
Prints wall-clock and CPU-time medians (the latter is the one-core cost when other processes
share the machine). Usage: python bench/bench_render.py [--frames N] [--scene ID] [--seed S] [--threads T]
"""
from __future__ import annotations

import argparse
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from avos_core.types import Pose  # noqa: E402
from plugins.citysim.city import build_city  # noqa: E402
from plugins.citysim.render import Renderer  # noqa: E402
from plugins.citysim.scenes import SCENES  # noqa: E402


def poses(scene, n: int) -> list[Pose]:
    rng = np.random.default_rng(1234)
    out = []
    for _ in range(n):
        x = scene.x_min + scene.step_x * rng.integers(0, int((scene.x_max - scene.x_min) / scene.step_x) + 1)
        y = scene.y_min + scene.step_x * rng.integers(0, int((scene.y_max - scene.y_min) / scene.step_x) + 1)
        z = max(scene.z_min, 1.0) + scene.step_z * rng.integers(0, int((scene.z_max - max(scene.z_min, 1.0)) / scene.step_z) + 1)
        out.append(Pose(float(x), float(y), float(z), float(90 * rng.integers(4)), float(rng.choice([0, -30, -60, -90]))))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    largest = max(SCENES.values(), key=lambda s: s.area_m2).scene_id
    ap.add_argument("--scene", default=largest)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    t0 = time.perf_counter()
    city = build_city(a.scene, a.seed)
    build_s = time.perf_counter() - t0
    r = Renderer(city, nthreads=a.threads)
    r.render(Pose(0, 0, 10))  # BVH build and first-touch allocations stay out of the figures
    ts, cpu, cast = [], [], []
    for p in poses(city.scene, a.frames):
        c0 = time.process_time()
        r._cast(p)
        cast.append(time.process_time() - c0)
        t, c = time.perf_counter(), time.process_time()
        r.render(p)
        ts.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    med = statistics.median(ts)
    mcpu, mcast = statistics.median(cpu), statistics.median(cast)
    s = city.scene
    print(f"scene {a.scene} (seed {a.seed}): {s.x_max - s.x_min:.0f} x {s.y_max - s.y_min:.0f} m = {s.area_m2:,.0f} m2, "
          f"z {s.z_min:g}..{s.z_max:g} m; {len(city.objects)} objects, {len(city.triangles):,} triangles, "
          f"atlas {city.atlas.shape[1]}x{city.atlas.shape[0]}; build {build_s:.2f} s")
    print(f"render 640x480 RGB+depth+instance+semantic, {a.threads} thread(s), {a.frames} frames: "
          f"median {med * 1000:.1f} ms = {1 / med:.1f} fps (p10 {np.percentile(ts, 10) * 1000:.1f} ms, "
          f"p90 {np.percentile(ts, 90) * 1000:.1f} ms); target >= 30 fps")
    # CPU time is what one core spends per frame; it stays meaningful when other processes
    # share the cores, which inflates the wall-clock figure
    print(f"CPU time per frame: median {mcpu * 1000:.1f} ms = {1 / mcpu:.1f} fps on one core "
          f"(ray casting alone {mcast * 1000:.1f} ms, shading and ids {max(mcpu - mcast, 0) * 1000:.1f} ms); "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
