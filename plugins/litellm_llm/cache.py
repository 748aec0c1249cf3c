"""The on-disk response cache: one JSON file per request key, written atomically.

Files hold the model's answer, its token usage and cost, never the request (images, keys).
Concurrent writers of the same key write the same content, so the last ``os.replace`` wins
harmlessly; a torn or foreign file reads as a miss.
"""
from __future__ import annotations

import json
import os
import re
import threading
import time
from pathlib import Path
from typing import Any, Optional

MODES = ("on", "replay", "off")


def default_dir() -> Path:
    return Path(os.environ.get("AVOS_LLM_CACHE") or Path.home() / ".cache" / "avos" / "llm")


class DiskCache:
    def __init__(self, root: Path, model: str):
        self.root = Path(root).expanduser()
        self.dir = self.root / re.sub(r"[^A-Za-z0-9._-]+", "_", model)
        self._tmp_seq = 0
        self._lock = threading.Lock()

    def _path(self, key: str) -> Path:
        return self.dir / key[:2] / f"{key}.json"

    def get(self, key: str) -> Optional[dict[str, Any]]:
        try:
            entry = json.loads(self._path(key).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return entry if isinstance(entry, dict) and entry.get("key") == key and "text" in entry else None

    def put(self, key: str, entry: dict[str, Any]) -> None:
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        with self._lock:
            self._tmp_seq += 1
            tmp = path.with_suffix(f".{os.getpid()}.{threading.get_ident()}.{self._tmp_seq}.tmp")
        tmp.write_text(json.dumps({"key": key, "created": time.time(), **entry}, ensure_ascii=False), encoding="utf-8")
        os.replace(tmp, path)
