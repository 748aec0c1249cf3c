"""citysim: the generated cities stay bit-identical across refactors of the generator.

The digests below were computed from the generator as it was before `CityBuilder` was split into
modules (commit d0a29c9's `plugins/citysim/city.py`). Any change to them is a change of every
benchmark built on these cities: bump them only with a commit that says why the cities changed.
Regenerate with `python tests/test_citysim_city_identity.py`.
"""
from __future__ import annotations

import hashlib

import numpy as np
import pytest

from avos_plugins.citysim.builder import build_city

SCENES = ("1", "2", "3", "4", "5", "6")
SEEDS = (0, 7)


def _canonical(v):
    """A repr-able form of `v` that keeps types apart (np.float32 vs float, tuple vs list)."""
    if isinstance(v, np.ndarray):
        return ("ndarray", v.dtype.str, v.shape, v.tolist())
    if isinstance(v, np.generic):
        return (type(v).__name__, v.item())
    if isinstance(v, dict):
        return ("dict", [(_canonical(k), _canonical(x)) for k, x in sorted(v.items(), key=lambda kv: repr(kv[0]))])
    if isinstance(v, (list, tuple)):
        return (type(v).__name__, [_canonical(x) for x in v])
    if isinstance(v, float):
        return ("float", v.hex())
    if v is None or isinstance(v, (bool, int, str)):
        return (type(v).__name__, v)
    raise TypeError(f"no canonical form for {type(v).__name__}")


def _array_digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(repr((a.dtype.str, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:24]


def city_digests(city) -> dict[str, str]:
    """Digests of a city's mesh (vertices, triangles, ids), `tri_attr`, atlas and objects."""
    objects = [(o.id, o.cls, o.name, o.color, o.center, o.aabb_min, o.aabb_max, o.attrs) for o in city.objects]
    header = (city.scene.scene_id, city.seed, city.outskirts_id, city.extent)
    return {
        "mesh": _array_digest(city.vertices, city.triangles, city.tri_ids),
        "tri_attr": _array_digest(city.tri_attr),
        "atlas": _array_digest(city.atlas),
        "objects": hashlib.sha256(repr(_canonical([header, objects])).encode()).hexdigest()[:24],
    }


EXPECTED: dict[tuple[str, int], dict[str, str]] = {
    ('1', 0): {'mesh': '7c57fa08d3e9f5a9ca12e497', 'tri_attr': '3f5e1013f4e3bbd81c959abe', 'atlas': '9e063a899de2340a56aaba4d', 'objects': 'dbeca05d8f9479e7d7b05ff9'},
    ('1', 7): {'mesh': '9d153c90166b01360fc30345', 'tri_attr': 'b0bcba1adc0223690cc7dac3', 'atlas': '71bef4299d20bd319e271494', 'objects': '5b5a949b06e5f40b06a4cf5a'},
    ('2', 0): {'mesh': '3a56e3a0b70190258039d72e', 'tri_attr': 'b5c873f504872112fc7cda62', 'atlas': 'e91486c44a8c4f65e6976290', 'objects': '212f5413299fe2ef3e53ccd8'},
    ('2', 7): {'mesh': '6751eff549df8ac47efa2afd', 'tri_attr': '59d0b66132896c98a04b8226', 'atlas': '2842a9f7d6a3990e1509aa2f', 'objects': '6e25aa940145ef1393123093'},
    ('3', 0): {'mesh': '1a21b3626185ec3e38d091de', 'tri_attr': 'e1a3fff4f21bde85d04c067c', 'atlas': '3979e868f77acbd5d264dc8c', 'objects': 'e14ba107337317c8ab16fadb'},
    ('3', 7): {'mesh': '345f6009460192d9cbd2e661', 'tri_attr': 'b4b7c5fa4df3992e32a48e73', 'atlas': '4a2c1bd144436973e76069b1', 'objects': '4d71a71c5f9b3f7fb426a942'},
    ('4', 0): {'mesh': '16f09aa3507df21cdcaa5f95', 'tri_attr': 'bbabd969cc1155ea7e7605fd', 'atlas': '40add1a101a2c1066612e3cf', 'objects': 'f6688d50a6450eeff3cc24eb'},
    ('4', 7): {'mesh': 'eacd4c9b6ac12895173bb978', 'tri_attr': 'c7800e4e4e9f97924aff29cb', 'atlas': '9b328e575c6764d867e27ab8', 'objects': '81d5d800bd00c94e8417e7e8'},
    ('5', 0): {'mesh': 'babfb4dd13c7ff8dfe858544', 'tri_attr': 'e7810ab5ffca8614482017c4', 'atlas': '1b1b43ce8f211d8eb4b86730', 'objects': '96148b8feb9744349232ab40'},
    ('5', 7): {'mesh': '077d6703ef49b858a7570514', 'tri_attr': '9a21179e7d6cb2825603c485', 'atlas': '3c33caa79132994a99e880cd', 'objects': '855598a4aa458ef1ec426d46'},
    ('6', 0): {'mesh': 'a21459ffd0587b3e94bd2d3f', 'tri_attr': 'a69e380d450f7a33f95de3ac', 'atlas': '80c14ee867508baa4f2720a0', 'objects': '09c22d0c4885e6a13cc0beec'},
    ('6', 7): {'mesh': 'ed7ba42db3cb643474414462', 'tri_attr': 'd90406459d238ddeb0b6d85d', 'atlas': '0444928835c772c82d070892', 'objects': '017834bf32f644f6c35e3f10'},
}


@pytest.mark.parametrize("scene_id", SCENES)
@pytest.mark.parametrize("seed", SEEDS)
def test_city_is_bit_identical_to_before_the_split(scene_id, seed):
    assert city_digests(build_city(scene_id, seed)) == EXPECTED[(scene_id, seed)]


if __name__ == "__main__":
    print("EXPECTED: dict[tuple[str, int], dict[str, str]] = {")
    for sid in SCENES:
        for s in SEEDS:
            print(f"    ({sid!r}, {s}): {city_digests(build_city(sid, s))!r},")
    print("}")
