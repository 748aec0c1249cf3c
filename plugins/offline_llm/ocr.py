"""Reading text in images with PP-OCR (`rapidocr-onnxruntime`, whose detection and recognition
ONNX models ship inside its wheel: nothing is downloaded), and matching what was read against
the names a target text gives.

OCR is the costliest thing the offline reasoner does (about 0.1 s a crop on one core against
~2 ms for a colour match), so `TextReader` only reads what a decision needs, remembers every
reading by the crop's pixels (a pure function of them: the cache cannot change a result), and
counts the readings asked for (cache hits included, so the count depends on the episode alone;
`bench/bench_step.py` times the engine itself).
"""
from __future__ import annotations

import difflib
import hashlib
import re
from collections import Counter, OrderedDict
from typing import Optional

import cv2
import numpy as np

from avos_core.errors import AvosError

_KEEP = re.compile(r"[^A-Z0-9]")


def squash(s: str) -> str:
    """Upper case letters and digits only: PP-OCR often drops the spaces of sign lettering."""
    return _KEEP.sub("", s.upper())


def name_match(read: str, name: str) -> float:
    """How well an OCR reading spells `name`, in [0, 1]: the best fuzzy ratio of the name against
    any window of the reading of the name's length (a reading may hold more than the name)."""
    a, b = squash(read), squash(name)
    if not a or not b:
        return 0.0
    if b in a:
        return 1.0
    n = len(b)
    if len(a) <= n:
        return difflib.SequenceMatcher(None, a, b).ratio()
    return max(difflib.SequenceMatcher(None, a[i:i + n], b).ratio() for i in range(len(a) - n + 1))


class TextReader:
    """PP-OCR on an image or a crop of it, with a content-keyed cache. Not thread-safe (the
    offline LLM serialises its callers)."""

    CACHE = 4096  # readings kept; a reading is a few short strings

    def __init__(self, min_score: float = 0.6):
        self.min_score = min_score
        self._engine = None
        self._cache: OrderedDict[bytes, list[tuple[str, float]]] = OrderedDict()
        self.counters: Optional[Counter] = None  # the asking episode's counters, set per query

    def _load(self):
        if self._engine is None:
            try:
                from rapidocr_onnxruntime import RapidOCR
            except ImportError as e:  # a broken install, not a config choice: say what to reinstall
                raise AvosError("the offline reasoner reads signs with rapidocr-onnxruntime, which is not "
                                f"importable ({e}); reinstall avos (pip install -e .)") from e
            # one thread: episodes already run one per core, and ONNX's own pool would oversubscribe them
            self._engine = RapidOCR(intra_op_num_threads=1, inter_op_num_threads=1, use_cls=False,
                                    print_verbose=False, det_limit_type="max", det_limit_side_len=960)
            # "max": the detector takes the image at the size `read` scaled it to (its default
            # scales every short side up to 736 pixels, ~20x the work on a sign crop)
        return self._engine

    def _run(self, rgb: np.ndarray) -> list:
        """PP-OCR's detection + recognition on an RGB image: [(box, text, confidence), ...]."""
        res, _ = self._load()(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), use_cls=False)
        return res or []

    def read(self, rgb: np.ndarray, box=None, min_side: int = 96) -> list[tuple[str, float]]:
        """(text, confidence) of every line read in `rgb` (or its `box` crop, padded), scaled up
        so that its short side has `min_side` pixels (small lettering is illegible to the
        detector below ~15 pixels), confidence >= `min_score`."""
        img = np.ascontiguousarray(rgb)
        if box is not None:
            h, w = img.shape[:2]
            x0, y0, x1, y1 = (int(round(v)) for v in box)
            px, py = max(2, (x1 - x0) // 8), max(2, (y1 - y0) // 8)
            x0, y0, x1, y1 = max(0, x0 - px), max(0, y0 - py), min(w, x1 + px), min(h, y1 + py)
            if x1 - x0 < 4 or y1 - y0 < 4:
                return []
            img = np.ascontiguousarray(img[y0:y1, x0:x1])
        key = hashlib.sha1(img.tobytes()).digest() + repr(img.shape).encode() + str(min_side).encode()
        if self.counters is not None:  # every reading asked for, cached or not: a count that cannot depend on what ran before
            self.counters["ocr_calls"] += 1
        hit = self._cache.get(key)
        if hit is not None:
            self._cache.move_to_end(key)
            return hit
        s = min_side / max(1, min(img.shape[:2]))
        if s > 1.0:
            img = cv2.resize(img, None, fx=min(s, 6.0), fy=min(s, 6.0), interpolation=cv2.INTER_CUBIC)
        img = cv2.copyMakeBorder(img, 16, 16, 16, 16, cv2.BORDER_REPLICATE)  # text touching the edge is missed
        out = [(str(t), float(s)) for _, t, s in self._run(img) if float(s) >= self.min_score and squash(str(t))]
        self._cache[key] = out
        if len(self._cache) > self.CACHE:
            self._cache.popitem(last=False)
        return out
