"""What citysim computes once and keeps on disk: built cities and generated benchmarks.

Both live under `avos_core.cachedir.cache_root()` ($AVOS_CACHE, else ~/.cache/avos) and are keyed by a digest of
the sources that made them, so an edit to citysim can never serve a stale city or task file.
"""
from __future__ import annotations

import functools
import hashlib
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any, Callable, Optional

from avos_core.cachedir import cache_root

CITYSIM_DIR = Path(__file__).resolve().parent


@functools.lru_cache(maxsize=None)
def sources_digest(*folders: Path) -> str:
    """A hash of the .py files directly in `folders` (names and bytes), 10 hex digits. Once per
    process: it names the code the process imported, and every city load and benchmark lookup asks."""
    h = hashlib.sha256()
    for folder in folders:
        for p in sorted(folder.glob("*.py")):
            h.update(p.name.encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:10]


def cached(name: str, make: Callable[[], Any], folder: str = "cities") -> Any:
    """`make()`'s value, kept in `cache_root()/folder/<citysim digest>-<name>.pkl`.

    Written to a temporary file and renamed, so processes racing on one entry each see a whole
    file; an unreadable entry is rebuilt. Entries of other source digests are removed when a
    new one is written (each edit of citysim would otherwise leave a few hundred MB behind).
    """
    digest = sources_digest(CITYSIM_DIR)
    root = cache_root() / folder
    path = root / f"{digest}-{name}.pkl"
    value = _load(path)
    if value is not None:
        return value
    value = make()
    tmp = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=root, suffix=".tmp")
        with os.fdopen(fd, "wb") as f:
            pickle.dump(value, f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
        tmp = None
        for old in root.glob("*.pkl"):
            if not old.name.startswith(digest + "-"):
                old.unlink(missing_ok=True)
    except OSError:  # a read-only or full disk: the value is still good, only not kept
        pass
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
    return value


def _load(path: Path) -> Optional[Any]:
    try:
        with open(path, "rb") as f:
            return pickle.load(f)
    except Exception:  # missing, truncated or foreign: rebuilt and replaced
        return None
