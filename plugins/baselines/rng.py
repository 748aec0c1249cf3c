"""Per-episode randomness for the baselines: a function of the configured seed and the task id only."""
from __future__ import annotations

import hashlib

import numpy as np


def episode_rng(seed: int, task_id: str) -> np.random.Generator:
    digest = hashlib.sha256(f"baselines:{seed}:{task_id}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))
