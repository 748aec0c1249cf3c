"""Built cities are kept on disk, keyed by citysim's sources: a second process loads, never regenerates."""
import pickle

import numpy as np
import pytest

from avos_plugins.citysim import builder, cache


@pytest.fixture
def fresh(monkeypatch, tmp_path):
    monkeypatch.setenv("AVOS_CACHE", str(tmp_path))
    monkeypatch.setattr(builder, "_CACHE", type(builder._CACHE)())  # an empty in-process cache: as a new process
    return tmp_path / "cities"


def same(a, b):
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("vertices", "triangles", "tri_attr", "tri_ids", "atlas")) \
        and pickle.dumps(a.objects) == pickle.dumps(b.objects) and (a.outskirts_id, a.extent) == (b.outskirts_id, b.extent)


def test_a_city_is_generated_once_then_loaded(fresh, monkeypatch):
    built = builder.build_city("1", 7)
    files = list(fresh.glob("*.pkl"))
    assert [f.name for f in files] == [f"{cache.sources_digest(cache.CITYSIM_DIR)}-1-7.pkl"]
    monkeypatch.setattr(builder, "_CACHE", type(builder._CACHE)())

    def boom(*a, **k):
        raise AssertionError("generated again although the disk cache holds it")

    monkeypatch.setattr(builder, "CityBuilder", boom)
    loaded = builder.build_city("1", 7)
    assert loaded is not built and same(loaded, built) and loaded.seed == 7 and loaded.scene.scene_id == "1"


def test_a_damaged_entry_is_rebuilt_and_other_versions_are_dropped(fresh, monkeypatch):
    fresh.mkdir(parents=True)
    stale = fresh / "0123456789-1-7.pkl"  # another version of citysim's sources
    stale.write_bytes(b"old")
    good = builder.build_city("1", 7)
    assert not stale.exists()
    entry = next(fresh.glob("*.pkl"))
    entry.write_bytes(entry.read_bytes()[:1000])  # truncated (a crash mid-write elsewhere)
    monkeypatch.setattr(builder, "_CACHE", type(builder._CACHE)())
    again = builder.build_city("1", 7)
    assert same(again, good) and entry.stat().st_size > 1000
