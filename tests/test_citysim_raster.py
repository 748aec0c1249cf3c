"""The OpenGL renderer (plugins/citysim/raster.py) against the ray caster, and the ray caster's fixed-cost fix.

Equivalence on 30 random poses over the six scenes (bench/bench_render.py prints the same figures
on 200): instance ids equal on >= 99.5 % of pixels, depth within 1 cm on >= 99 %, the oracle's
visibility judgement equal on >= 99.5 % of (pose, seen object) pairs, a small RGB difference.
"""
from __future__ import annotations

import contextlib
import threading

import numpy as np
import pytest

from avos_core.config import build
from avos_core.errors import AvosError
from avos_core.types import Intrinsics, Pose, Task
from avos_plugins.citysim import city as C
from avos_plugins.citysim import raster
from avos_plugins.citysim import render as R
from avos_plugins.citysim.builder import CityBuilder, build_city
from avos_plugins.citysim.scenes import SCENES, scene_info, scene_spec

WHY = raster.unavailable()
needs_gl = pytest.mark.skipif(WHY is not None, reason=f"no OpenGL context here: {WHY}")


@needs_gl
def test_raster_frames_match_the_ray_caster_on_random_poses_over_all_scenes():
    counts, per_scene = [], {}
    for scene in SCENES:
        city = build_city(scene, 0)
        rc, rs = R.Renderer(city), raster.RasterRenderer(city)
        for pose in raster.random_poses(city, 5, seed=int(scene)):
            a, b = rc.render(pose), rs.render(pose)
            for x, y in zip(a, b):
                assert x.shape == y.shape and x.dtype == y.dtype
            counts.append(raster.compare(a, b, min_pixels=50))
        per_scene[scene] = raster.summarise(counts[-5:])
    s = raster.summarise(counts)
    print(s, per_scene)
    assert s["inst_equal_pct"] >= 99.5 and s["sem_equal_pct"] >= 99.5
    assert s["depth_1cm_pct"] >= 99.0
    assert s["visibility_agree_pct"] >= 99.5
    assert s["rgb_mad"] < 1.0  # measured about 0.05 (of 255)


def test_closed_triangles_are_never_seen_from_behind_from_outside():
    """What the raster renderer's back-face culling relies on: from poses outside every closed
    object, the ray caster's first hit on a triangle marked `closed` faces the camera (but for a ray
    that slips through a shared edge: one pixel in 24 frames when this was written)."""
    seen, behind = 0, 0
    for scene in SCENES:
        city = build_city(scene, 0)
        assert 0.3 < city.closed.mean() < 0.95  # buildings and grounded boxes are, cars and signs are not
        rc = R.Renderer(city)
        V = city.vertices[city.triangles]
        # the side the raster renderer culls: the triangle's own normal, turned to agree with its outward one
        normal = np.cross(V[:, 1] - V[:, 0], V[:, 2] - V[:, 0])
        normal *= np.sign(np.einsum("ij,ij->i", normal, city.tri_attr[:, 10:13]))[:, None]
        for pose in raster.random_poses(city, 4, seed=40 + int(scene)):
            _, _, prim, _, _ = rc._hits(pose)
            hit = np.flatnonzero(prim < len(normal))
            shut = hit[city.closed[prim[hit]]]
            facing = np.einsum("ij,ij->i", rc._rays[shut, 3:6], normal[prim[shut]])
            seen += len(shut)
            behind += int(np.count_nonzero(facing >= 0))
    assert seen > 10 ** 6 and behind <= 1e-5 * seen, (behind, seen)


def test_which_boxes_are_closed():
    from avos_plugins.citysim.mesh import MeshBuilder
    from avos_plugins.citysim.textures import Tex

    mb = MeshBuilder()
    tex = Tex(0, 0, 4, 4)
    mb.box(0, 0, 0.0, 0, 1, 1, 1, tex, 1, 0)                 # on the ground
    mb.box(5, 0, C.SIDEWALK_Z, 0, 1, 1, 1, tex, 2, 0)        # on a sidewalk
    mb.box(9, 0, 2.0, 0, 1, 1, 1, tex, 3, 0)                 # floating, open below: a camera under it sees in
    mb.box(13, 0, 2.0, 0, 1, 1, 1, tex, 4, 0, bottom=True)   # floating, closed
    mb.quad([0, 0, 5], [1, 0, 0], [0, 1, 0], tex, 5, 0)     # a lone panel
    with mb.closed():
        mb.quad([0, 0, 6], [1, 0, 0], [0, 1, 0], tex, 6, 0)
    _, _, _, ids, closed = mb.arrays()
    assert {i: bool(closed[ids[:, 0] == i].all()) for i in range(1, 7)} == {1: True, 2: True, 3: False, 4: True, 5: False, 6: True}
    assert {i: bool(closed[ids[:, 0] == i].any()) for i in (3, 5)} == {3: False, 5: False}


@needs_gl
def test_raster_draws_open_triangles_from_both_sides():
    """Floating boxes without a bottom (a car's body, a sign's panel): their triangles are not culled,
    whichever side the camera looks at them from (as the ray caster sees them)."""
    city = build_city("1", 0)
    rc, rs = R.Renderer(city), raster.RasterRenderer(city)
    V = city.vertices[city.triangles]
    floating = np.flatnonzero(~city.closed & (V[:, :, 2].min(axis=1) > 1.5))
    assert len(floating)
    for t in floating[:: max(1, len(floating) // 4)][:4]:
        g = np.cross(V[t, 1] - V[t, 0], V[t, 2] - V[t, 0])
        g /= np.linalg.norm(g)
        for side in (1.0, -1.0):
            d = -side * g  # looking at the triangle from the side `side * g` points to
            eye = V[t].mean(axis=0) + side * 0.8 * g
            pose = Pose(float(eye[0]), float(eye[1]), float(eye[2]), float(np.degrees(np.arctan2(d[1], d[0]))),
                        float(np.degrees(np.arcsin(np.clip(d[2], -1.0, 1.0)))))
            a, b = rc.render(pose), rs.render(pose)
            oid = int(city.tri_ids[t, 0])
            assert np.count_nonzero(a[2] == oid) > 0
            assert np.mean(a[2] == b[2]) >= 0.99, (t, side)


@needs_gl
def test_raster_is_deterministic_and_its_oracle_paths_agree():
    city = build_city("2", 0)
    a, b = raster.RasterRenderer(city), raster.RasterRenderer(city)
    pose = Pose(10.0, -20.0, 12.0, 30.0, -25.0)
    f1, f2, f3 = a.render(pose), a.render(pose), b.render(pose)
    for x, y, z in zip(f1, f2, f3):
        assert x.tobytes() == y.tobytes() == z.tobytes()
    assert np.array_equal(a.instance(pose), f1[2])
    oid = int(np.bincount(f1[2][f1[2] >= 0]).argmax())
    assert a.count_visible(pose, oid) == int(np.count_nonzero(f1[2] == oid)) > 0
    # from another thread (the runner's slots): the GL thread does the work, same bytes
    out = []
    t = threading.Thread(target=lambda: out.append(b.render(pose)))
    t.start()
    t.join()
    assert all(x.tobytes() == y.tobytes() for x, y in zip(out[0], f1))
    # other resolutions keep the camera model (pixel centres, the scaled intrinsics)
    small = Intrinsics().scaled(160, 120)
    c, d = R.Renderer(city, small).render(pose), raster.RasterRenderer(city, small).render(pose)
    assert np.mean(c[2] == d[2]) > 0.99 and c[0].shape == d[0].shape == (120, 160, 3)


@needs_gl
def test_repeated_tiles_wrap_like_the_ray_caster():
    g = CityBuilder(scene_spec("1"), 0)
    lot = g.new("parking lot")
    g.mb.ground(-30.0, -30.0, 30.0, 30.0, 0.0, g.tex["bay"], lot, C.CLS["parking lot"], (2.5, 5.0))  # split, repeated
    wall = g.new("building")
    g.mb.box(0.0, 12.0, 0.0, 0.0, 20.0, 4.0, 9.0, {"all": g.tex["roof"]}, wall, C.CLS["building"],
             rep={"front": (5.0, 3.0), "back": (5.0, 3.0)})
    city = g.finish()
    # texel for texel, but where a texture coordinate falls on a texel edge: rare from a generic
    # pose, a few rows of them when the camera sits on the tile grid looking straight down
    for pose, share in ((Pose(0.3, 0.7, 19.3, 3.0, -87.0), 0.999), (Pose(-3.0, -8.0, 3.0, 80.0, -10.0), 0.999),
                        (Pose(0.0, 0.0, 20.0, 0.0, -90.0), 0.97)):
        a, b = R.Renderer(city).render(pose), raster.RasterRenderer(city).render(pose)
        assert np.mean(a[2] == b[2]) > 0.999
        same = np.all(a[0] == b[0], axis=2)
        assert same.mean() > share, (pose, same.mean())
        assert np.abs(a[0].astype(int) - b[0].astype(int)).mean() < 0.2


@needs_gl
def test_raster_shadows_change_only_rgb():
    city = build_city("1", 0)
    pose = Pose(0.0, 0.0, 15.0, 45.0, -40.0)
    plain = raster.RasterRenderer(city).render(pose)
    shaded = raster.RasterRenderer(city, shadows=True).render(pose)
    ray = R.Renderer(city, shadows=True).render(pose)
    assert np.array_equal(plain[2], shaded[2]) and np.array_equal(plain[1], shaded[1])
    darker = np.any(shaded[0] < plain[0], axis=2)
    assert 0.02 < darker.mean() < 0.6
    # a shadow map against one occlusion ray per pixel: the same shadows but near their edges
    assert np.abs(shaded[0].astype(int) - ray[0].astype(int)).mean() < 3.0


def test_simulator_renderer_option():
    def sim(**cfg):
        return build("simulator", {"name": "citysim", "width": 160, "height": 120, **cfg}, "simulator")

    with pytest.raises(AvosError, match="renderer"):
        sim(renderer="pathtracer")
    task = Task("t1", scene_info("1"), "easy", "", "a thing", (0.0, 0.0, 0.0), Pose(0.0, 0.0, 10.0, 0.0, -30.0),
                extras={"scene_seed": 0})
    ray = sim(renderer="raycast")
    o1 = ray.reset(task)
    assert isinstance(ray.renderer, R.Renderer)
    if WHY is None:
        gl = sim()  # the default
        o2 = gl.reset(task)
        assert isinstance(gl.renderer, raster.RasterRenderer)
        assert o1.rgb.shape == o2.rgb.shape and o1.depth.dtype == o2.depth.dtype
        assert np.mean(ray.privileged_frame().instance == gl.privileged_frame().instance) > 0.99
        assert gl.target_visible() == ray.target_visible()


def test_ray_caster_fixed_cost_fix_keeps_frames_bit_identical(monkeypatch):
    """The ray rotation on one BLAS thread and the sky pixels from the miss mask change no bit."""
    city = build_city("3", 0)
    r = R.Renderer(city)
    poses = [Pose(0.0, 0.0, 30.0, 0.0, 0.0), Pose(40.0, -20.0, 12.0, 135.0, -30.0), Pose(-60.0, 50.0, 50.0, -90.0, -90.0)]
    fixed = [r.render(p) for p in poses]
    monkeypatch.setattr(R, "one_blas_thread", contextlib.nullcontext)  # numpy's BLAS with all its threads
    for p, f in zip(poses, fixed):
        again = r.render(p)
        assert all(x.tobytes() == y.tobytes() for x, y in zip(f, again))
        _, _, prim, ground, sky = r._hits(p)
        miss = np.flatnonzero(prim == r.t.n)
        assert np.array_equal(sky, np.setdiff1d(miss, ground, assume_unique=True))  # what the sky used to be
