"""`Detections` in its two forms (dense masks, or one index image for masks that never overlap)
answers every question the same way."""
import numpy as np
import pytest

from avos_core.types import Detections


def both_forms(n=7, h=24, w=32, seed=0):
    rng = np.random.default_rng(seed)
    index = rng.integers(-1, n, size=(h, w)).astype(np.int8)
    index[0, 0] = n - 1  # every detection has a pixel
    masks = index[None] == np.arange(n, dtype=np.int8)[:, None, None]
    boxes, scores = np.zeros((n, 4)), rng.random(n)
    labels = [["car", "tree", "shop"][k % 3] for k in range(n)]
    return Detections(masks, boxes, labels, scores), Detections(None, boxes, labels, scores, index=index)


def test_the_index_form_answers_as_the_dense_form():
    dense, compact = both_forms()
    assert dense.shape == compact.shape == (24, 32)
    for i in range(len(dense)):
        assert np.array_equal(dense.mask(i), compact.mask(i))
    assert np.array_equal(dense.areas(), compact.areas()) and compact.areas().dtype == np.int64
    assert np.array_equal(dense.pixel_detection(), compact.pixel_detection())
    own = compact.pixel_detection()
    own[0, 0] = 3
    assert own.dtype == np.int64 and compact.index[0, 0] == 6  # the caller's copy, not the index image
    for classes in (["car", "tree", "shop"], ["shop", "car"], []):
        assert np.array_equal(dense.label_image(classes), compact.label_image(classes))
    assert set(np.unique(compact.label_image(["shop", "car"]))) <= {-1, 0, 1}


def test_overlapping_masks_resolve_to_the_higher_score_then_the_later():
    m = np.zeros((3, 2, 2), bool)
    m[:, 0, 0] = True  # all three cover this pixel
    m[0, 1, 1] = m[1, 1, 1] = True
    det = Detections(m, np.zeros((3, 4)), ["car", "tree", "bus"], np.array([0.9, 0.9, 0.5]))
    assert det.pixel_detection().tolist() == [[1, -1], [-1, 1]]  # equal scores: the later wins
    # a label outside the classes paints nothing: the lower-scored known mask shows through
    assert det.label_image(["bus", "car"]).tolist() == [[1, -1], [-1, 1]]
    assert det.areas().tolist() == [2, 2, 1]


def test_exactly_one_form_is_given():
    with pytest.raises(ValueError, match="exactly one of masks"):
        Detections(None, np.zeros((0, 4)), [], np.zeros(0))
    with pytest.raises(ValueError, match="exactly one of masks"):
        Detections(np.zeros((0, 2, 2), bool), np.zeros((0, 4)), [], np.zeros(0), index=np.full((2, 2), -1))
    assert len(Detections.empty(4, 5)) == 0 and Detections.empty(4, 5).shape == (4, 5)
