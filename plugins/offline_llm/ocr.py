"""Reading text in images with PP-OCR (`rapidocr-onnxruntime`, whose detection and recognition
ONNX models ship inside its wheel: nothing is downloaded), and matching what was read against
the names a target text gives.

OCR is the costliest thing the offline reasoner does (about 0.1 s a crop on one core against
~2 ms for a colour match), so `TextReader` only reads what a decision needs, remembers every
reading by the crop's pixels (a pure function of them: the cache cannot change a result), and
counts the readings asked for (cache hits included, so the count depends on the episode alone;
`bench/bench_step.py` times the engine itself). `ReadingStore` keeps the readings on disk for
the next process and the next run.
"""
from __future__ import annotations

import difflib
import hashlib
import importlib.metadata
import json
import os
import platform
import re
import sqlite3
from collections import Counter, OrderedDict
from pathlib import Path
from typing import Optional

import cv2
import numpy as np

from avos_core.cachedir import cache_root
from avos_core.errors import AvosError

# the engine's options: part of what a reading is a function of, so part of the store's name
ENGINE_OPTIONS = dict(intra_op_num_threads=1, inter_op_num_threads=1, use_cls=False, print_verbose=False,
                      det_limit_type="max", det_limit_side_len=960)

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


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:  # no engine: `TextReader._load` says so when a reading is asked
        return "missing"


def _cpu_features() -> str:
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as feats
    return ",".join(sorted(k for k, v in feats.items() if v))


class ReadingStore:
    """PP-OCR readings on disk, shared by processes and runs: crop key -> lines, in one SQLite file.

    A reading is a pure function of the crop's pixels and the engine: its versions, its options,
    the minimum confidence kept, and this CPU's instruction set (ONNX Runtime picks its kernels by
    it). The file is named by a hash of all of those, so a store can only answer what the engine
    would have read, and results stay a function of (config, task, seed) however warm it is.
    SQLite rather than the LLM cache's file per answer: a run makes tens of thousands of readings
    of a few bytes each. A store that cannot be opened or written (a read-only disk) is skipped.
    """

    def __init__(self, folder: Path, min_score: float):
        versions = [_version(d) for d in ("rapidocr-onnxruntime", "onnxruntime")]
        ident = repr((versions, sorted(ENGINE_OPTIONS.items()), min_score, platform.machine(), _cpu_features()))
        self.path = Path(folder) / f"readings-{hashlib.sha256(ident.encode()).hexdigest()[:12]}.sqlite"
        self._db: Optional[sqlite3.Connection] = None
        self._pid = -1
        self.broken = False

    def _conn(self) -> Optional[sqlite3.Connection]:
        if self.broken:
            return None
        if self._db is None or self._pid != os.getpid():  # a connection does not survive a fork
            try:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                db = sqlite3.connect(self.path, timeout=30.0, isolation_level=None, check_same_thread=False)
                db.execute("PRAGMA synchronous=NORMAL")  # a reading lost in a power cut is only read again
                db.execute("CREATE TABLE IF NOT EXISTS readings (key BLOB PRIMARY KEY, lines TEXT NOT NULL)")
            except (sqlite3.Error, OSError):
                self.broken = True
                return None
            self._db, self._pid = db, os.getpid()
        return self._db

    def get(self, key: bytes) -> Optional[list[tuple[str, float]]]:
        db = self._conn()
        if db is None:
            return None
        try:
            row = db.execute("SELECT lines FROM readings WHERE key = ?", (key,)).fetchone()
            return None if row is None else [(str(t), float(c)) for t, c in json.loads(row[0])]
        except (sqlite3.Error, ValueError, TypeError):  # a damaged file or row: read again
            return None

    def put(self, key: bytes, lines: list[tuple[str, float]]) -> None:
        db = self._conn()
        if db is None:
            return
        try:  # JSON writes a float's repr, which reads back as the same float
            db.execute("INSERT OR IGNORE INTO readings VALUES (?, ?)", (key, json.dumps(lines)))
        except sqlite3.Error:
            pass


class TextReader:
    """PP-OCR on an image or a crop of it, with a content-keyed cache (and `store` behind it). Not
    thread-safe (the offline LLM serialises its callers)."""

    CACHE = 4096  # readings kept in memory; a reading is a few short strings

    def __init__(self, min_score: float = 0.6, store: bool = False):
        self.min_score = min_score
        self._engine = None
        self._cache: OrderedDict[bytes, list[tuple[str, float]]] = OrderedDict()
        self.store = ReadingStore(cache_root() / "ocr", min_score) if store else None
        self.counters: Optional[Counter] = None  # the asking episode's counters, set per query

    def _load(self):
        if self._engine is None:
            try:
                from rapidocr_onnxruntime import RapidOCR
            except ImportError as e:  # a broken install, not a config choice: say what to reinstall
                raise AvosError("the offline reasoner reads signs with rapidocr-onnxruntime, which is not "
                                f"importable ({e}); reinstall avos (pip install -e .)") from e
            # one thread: episodes already run one per core, and ONNX's own pool would oversubscribe them.
            # det_limit_type "max": the detector takes the image at the size `read` scaled it to (its
            # default scales every short side up to 736 pixels, ~20x the work on a sign crop)
            self._engine = RapidOCR(**ENGINE_OPTIONS)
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
        hit = self.store.get(key) if self.store is not None else None
        if hit is not None:
            self._remember(key, hit)
            return hit
        s = min_side / max(1, min(img.shape[:2]))
        if s > 1.0:
            img = cv2.resize(img, None, fx=min(s, 6.0), fy=min(s, 6.0), interpolation=cv2.INTER_CUBIC)
        img = cv2.copyMakeBorder(img, 16, 16, 16, 16, cv2.BORDER_REPLICATE)  # text touching the edge is missed
        out = [(str(t), float(s)) for _, t, s in self._run(img) if float(s) >= self.min_score and squash(str(t))]
        if self.store is not None:
            self.store.put(key, out)
        self._remember(key, out)
        return out

    def _remember(self, key: bytes, lines: list[tuple[str, float]]) -> None:
        self._cache[key] = lines
        if len(self._cache) > self.CACHE:
            self._cache.popitem(last=False)
