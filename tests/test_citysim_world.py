"""citysim: determinism, camera geometry, segmentation vs depth, the vocabulary and object model."""
from __future__ import annotations

import numpy as np
import pytest

from avos_nav.geometry import backproject
from avos_core.types import Intrinsics, Pose
from avos_plugins.citysim import city as C
from avos_plugins.citysim.builder import CityBuilder, build_city
from avos_plugins.citysim.city import VOCABULARY
from avos_plugins.citysim.render import MAX_DEPTH, Renderer, target_image
from avos_plugins.citysim.scenes import SCENES, scene_info, scene_spec

SMALL = Intrinsics().scaled(160, 120)


def fresh_city(scene_id: str, seed: int):
    """A city generated now, bypassing the per-process cache."""
    g = CityBuilder(scene_spec(scene_id), seed)
    g.generate()
    return g.finish()


def wall_city(x: float = 10.0):
    """A hand-made world: one big wall facing -x at distance `x`, nothing else."""
    g = CityBuilder(scene_spec("1"), 0)
    wid = g.new("building", color="white")
    g.mb.quad([x, -50.0, 50.0], [0, 100.0, 0], [0, 0, -100.0], g.atlas.solid((200, 200, 200)), wid, C.CLS["building"])
    return g.finish(), wid


def test_scenes_cover_the_published_records():
    assert sorted(SCENES) == ["1", "2", "3", "4", "5", "6"]
    # sizes, altitude ranges and steps of the four CityAVOS records (x and y swapped into ENU)
    expect = {"1": (70, 80, 1, 16, 10, 5), "2": (180, 190, 1, 16, 10, 5), "3": (360, 230, 1, 51, 20, 10),
              "4": (240, 420, 0, 110, 10, 5)}
    for sid, (w, h, z0, z1, sx, sz) in expect.items():
        s = scene_info(sid)
        assert (s.x_max - s.x_min, s.y_max - s.y_min, s.z_min, s.z_max, s.step_x, s.step_z) == (w, h, z0, z1, sx, sz)
        assert s.x_min == -s.x_max and s.y_min == -s.y_max  # re-centred on the origin
    areas = [scene_info(s).area_m2 for s in SCENES]
    assert min(areas) == 5600 and max(areas) == 100800
    with pytest.raises(Exception, match="valid: 1, 2, 3, 4, 5, 6"):
        scene_info("9")


def test_same_seed_same_bytes_other_seed_other_city():
    a, b = fresh_city("1", 7), fresh_city("1", 7)
    assert a.vertices.tobytes() == b.vertices.tobytes()
    assert a.tri_attr.tobytes() == b.tri_attr.tobytes() and a.atlas.tobytes() == b.atlas.tobytes()
    assert [(o.cls, o.name, o.color) for o in a.objects] == [(o.cls, o.name, o.color) for o in b.objects]
    pose = Pose(0, 0, 15, 30, -40)
    ra, rb = Renderer(a, SMALL).render(pose), Renderer(b, SMALL).render(pose)
    for x, y in zip(ra, rb):
        assert x.tobytes() == y.tobytes()
    c = fresh_city("1", 8)
    assert c.vertices.shape != a.vertices.shape or c.vertices.tobytes() != a.vertices.tobytes()
    assert build_city("1", 7) is build_city("1", 7)  # cached per process


def test_every_listed_class_is_generated_with_ids_and_boxes():
    city = build_city("2", 0)
    classes = {o.cls for o in city.objects}
    assert set(VOCABULARY) <= classes, set(VOCABULARY) - classes
    assert [o.id for o in city.objects] == list(range(1, len(city.objects) + 1))
    ids = set(np.unique(city.tri_ids[:, 0]))
    for o in city.objects:
        if o.attrs.get("outskirts"):
            continue
        assert o.id in ids and np.all(o.aabb_min <= o.aabb_max), o
        assert city.tri_ids[city.tri_ids[:, 0] == o.id, 1].tolist() == [VOCABULARY.index(o.cls)] * int(np.sum(city.tri_ids[:, 0] == o.id))
    shops = city.objects_of("shop")
    assert all(s.name and city.object(s.attrs["signboard"]).name == s.name for s in shops)
    cars = city.objects_of("car", "police car", "truck", "jeep")
    assert len({c.color for c in cars}) >= 5
    lot_cars = [c for c in cars if c.attrs.get("parked") == "parking lot"]
    assert lot_cars and all("neighbours" in c.attrs for c in lot_cars)
    assert any("parking lot" in o.attrs.get("near", []) for o in city.objects_of("cabinet", "garbage station", "car"))


def test_planar_depth_of_a_known_plane_and_pixel_projection():
    city, wid = wall_city(10.0)
    r = Renderer(city, Intrinsics())
    rgb, depth, inst, sem = r.render(Pose(0, 0, 5, 0, 0))
    # planar (not range) depth: constant over a fronto-parallel wall, corners included
    assert depth.dtype == np.float32 and depth.shape == (480, 640)
    assert np.allclose(depth, 10.0, atol=1e-4)
    assert np.all(inst == wid) and np.all(sem == VOCABULARY.index("building"))
    # a wall at 150 m is clipped to 100 m like the reference depth
    far, _ = wall_city(150.0)
    assert np.all(Renderer(far, SMALL).render(Pose(0, 0, 5))[1] == MAX_DEPTH)
    # a 1 m square 10 m ahead, 2 m right and 1 m up: where the pinhole model puts it
    g = CityBuilder(scene_spec("1"), 0)
    mid = g.new("sign", color="red")
    g.mb.quad([10.0, -1.5, 6.5], [0, -1.0, 0], [0, 0, -1.0], g.atlas.solid((255, 0, 0)), mid, C.CLS["sign"])
    sq = g.finish()
    _, d2, i2, _ = Renderer(sq, Intrinsics()).render(Pose(0, 0, 5, 0, 0))
    vs, us = np.nonzero(i2 == mid)
    # x right = -y world: [1.5, 2.5] m right, [0.5, 1.5] m up at 10 m -> fx * X / Z + cx
    assert (us.min(), us.max() + 1) == (320 + 48, 320 + 80)
    assert (vs.min(), vs.max() + 1) == (240 - 48, 240 - 16)
    assert np.all(i2[d2 >= MAX_DEPTH] == -1)  # nothing else: sky, no ground plane in a hand-made world


def test_segmentation_agrees_with_depth():
    city = build_city("1", 0)
    r = Renderer(city, SMALL)
    for pose in (Pose(0, 0, 12, 45, -35), Pose(-20, 10, 5, -90, -10), Pose(10, -10, 16, 180, -90)):
        rgb, depth, inst, sem = r.render(pose)
        assert rgb.shape == (120, 160, 3) and rgb.dtype == np.uint8
        assert np.all((inst >= 0) == (sem >= 0))
        assert np.all(depth[inst < 0] == MAX_DEPTH)  # sky
        world, flat = backproject(depth, SMALL, pose)
        ids = inst.reshape(-1)[flat]
        assert np.all(ids >= 0)
        lo = np.array([city.object(i).aabb_min for i in ids])
        hi = np.array([city.object(i).aabb_max for i in ids])
        # every depth pixel back-projects onto the object its instance id names
        assert np.all(world >= lo - 0.05) and np.all(world <= hi + 0.05)
        classes = np.array(VOCABULARY)[sem.reshape(-1)[flat]]
        assert all(classes[k] == city.object(i).cls for k, i in enumerate(ids[:200]))


def test_target_image_shows_the_object_up_close():
    city = build_city("1", 0)
    shop = next(o for o in city.objects_of("signboard") if o.attrs["in_bounds"])
    img = target_image(city, shop.id, 320, 240)
    assert img.shape == (240, 320, 3)
    from avos_plugins.citysim.render import close_up_pose

    pose = close_up_pose(city, shop.id)
    n = Renderer(city, Intrinsics().scaled(320, 240)).count_visible(pose, shop.id)
    assert 0.02 * 320 * 240 < n < 0.9 * 320 * 240  # the object is big in the frame, with context around


def test_count_visible_matches_the_full_instance_image():
    city = build_city("1", 0)
    r = Renderer(city, SMALL)
    pose = Pose(0, 0, 14, 60, -40)
    inst = r.render(pose)[2]
    ids, counts = np.unique(inst[inst >= 0], return_counts=True)
    for oid, n in list(zip(ids, counts))[:25]:
        assert r.count_visible(pose, int(oid)) == n
    hidden = next(o.id for o in city.objects if o.id not in set(ids.tolist()))
    assert r.count_visible(pose, hidden) == 0


def test_look_command_writes_pngs_and_names_bad_input(tmp_path, capsys):
    from avos_core.images import read_rgb
    from avos_plugins.citysim.__main__ import main

    assert main(["render", "--scene", "1", "--pose", "0,0,15,45,-40", "--width", "64", "--height", "48",
                 "--out", str(tmp_path)]) == 0
    img = read_rgb(next(tmp_path.glob("scene1_*.png")))
    assert img.shape == (48, 64, 3) and img.std() > 10
    assert main(["render", "--scene", "1", "--pose", "0,0", "--out", str(tmp_path)]) == 2
    assert main(["render", "--scene", "9", "--out", str(tmp_path)]) == 2
    assert "valid: 1, 2, 3, 4, 5, 6" in capsys.readouterr().err


def test_shadows_only_darken_lit_surfaces():
    city = build_city("2", 0)
    pose = Pose(0, 0, 15, 45, -40)
    plain = Renderer(city, SMALL).render(pose)
    shaded = Renderer(city, SMALL, shadows=True).render(pose)
    for a, b in zip(plain[1:], shaded[1:]):
        assert a.tobytes() == b.tobytes()  # depth and ids do not depend on lighting
    darker = shaded[0].astype(int).sum(2) < plain[0].astype(int).sum(2)
    assert 0.01 < darker.mean() < 0.8  # some of the ground lies in building shadows, not all of it
    assert np.all(shaded[0].astype(int).sum(2) <= plain[0].astype(int).sum(2))
