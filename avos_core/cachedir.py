"""Where avos keeps what it computes once and reuses (built cities, generated benchmarks, OCR
readings): $AVOS_CACHE, else ~/.cache/avos. Each user of it keys its entries by what made them."""
from __future__ import annotations

import os
from pathlib import Path


def cache_root(cfg_dir: str = "") -> Path:
    """`cfg_dir` when a config names one, else $AVOS_CACHE, else ~/.cache/avos."""
    if cfg_dir:
        return Path(cfg_dir).expanduser()
    env = os.environ.get("AVOS_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "avos"
