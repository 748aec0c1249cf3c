"""The lattice DBSCAN of the exploitation advice gives sklearn's labels, numbered the same way."""
import numpy as np
import pytest
from sklearn.cluster import DBSCAN

from avos_plugins.prpsearcher.planner import dbscan_lattice, row_keys


@pytest.mark.parametrize("seed", range(40))
def test_lattice_dbscan_equals_sklearn(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 120))
    cells = np.unique(rng.integers(0, int(rng.integers(3, 12)), size=(n, 3)), axis=0)
    cells = cells[rng.permutation(len(cells))]
    weight = rng.integers(1, 4, size=len(cells)).astype(float) if seed % 2 else np.ones(len(cells))
    eps = float(rng.choice([1.0, 1.5, 2.0]))
    want = DBSCAN(eps=eps, min_samples=3).fit(cells, sample_weight=weight).labels_
    got = dbscan_lattice(cells, weight, eps, 3)
    assert got is not None and np.array_equal(got, want)


def test_lattice_dbscan_declines_what_it_cannot_do_exactly():
    assert dbscan_lattice(np.array([[0.5, 0.0, 0.0]]), np.ones(1), 1.0, 3) is None  # not on the lattice
    assert dbscan_lattice(np.zeros((2, 3)), np.ones(2), 10.0, 3) is None  # eps too large: sklearn does it


def test_row_keys_give_numpy_unique_rows():
    """The exploitation advice's coarse voxels: unique keys give np.unique(rows, axis=0)'s rows,
    inverse and counts, in its order."""
    rng = np.random.default_rng(5)
    for n, hi in ((1, 3), (7, 2), (500, 9), (20000, 400)):
        rows = rng.integers(0, hi, (n, 3))
        for f in (1, 2, 8):
            q = rows // f
            want, want_inv, want_n = np.unique(q, axis=0, return_inverse=True, return_counts=True)
            _, first, inv, cnt = np.unique(row_keys(q), return_index=True, return_inverse=True, return_counts=True)
            assert np.array_equal(q[first], want) and np.array_equal(inv, want_inv.reshape(-1)) and np.array_equal(cnt, want_n)
