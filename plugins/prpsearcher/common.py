"""Small helpers shared by the PRPSearcher stages."""
from __future__ import annotations

import time
from collections import defaultdict
from contextlib import contextmanager

from avos_core.interfaces import Memory


@contextmanager
def timed(memory: Memory, stage: str):
    """Accumulate wall time of a stage into ``memory.timings[stage]`` (a list per step)."""
    if not hasattr(memory, "timings"):
        memory.timings = defaultdict(list)
    t0 = time.perf_counter()
    try:
        yield
    finally:
        memory.timings[stage].append(time.perf_counter() - t0)
