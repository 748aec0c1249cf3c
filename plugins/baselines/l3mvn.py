"""L3MVN (Yu et al. 2023) in 3D: frontiers scored by a language query over the classes mapped near them.

The paper's authors replaced L3MVN's 2D semantic map by a 3D one merged with the frontier map;
here the baseline mapping perceiver keeps per-voxel class counts (prompted with the segmenter's
whole vocabulary, as L3MVN uses a fixed detector vocabulary) next to the occupancy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from avos_plugins.baselines.queries import FrontierScoreQuery
from avos_core.config import check_ranges
from avos_core.interfaces import Memory
from avos_core.types import Observation

from avos_plugins.baselines.common import FrontierConfig, FrontierPlanner, require_map


@dataclass
class L3MVNConfig(FrontierConfig):
    """Options of the L3MVN planner."""

    radius: float = 0.0  # classes mapped within this distance (m) of a frontier voxel count as near it; 0: 2 * step_x
    threshold: float = 0.3  # go to the best-scored frontier when its score reaches this (L3MVN zero-shot: 0.3)
    low_threshold: float = 0.1  # else the nearest frontier scoring at least this
    default_score: float = 0.05  # score of a frontier with no mapped class near it (never asked about)

    def validate(self) -> None:
        score = ">= 0 (a frontier score is 0..1; above 1: never)"
        check_ranges(self, {"radius": (0, None, ">= 0 (metres; 0: 2 * step_x)"), "threshold": (0, None, score),
                            "low_threshold": (0, None, score), "default_score": (0, 1, "0..1, a frontier score")})


class L3MVNPlanner(FrontierPlanner):
    """Frontier choice by the zero-shot rule: best above 0.3, else nearest above 0.1, else nearest."""

    name = "l3mvn"
    Config = L3MVNConfig

    def near_classes(self, frontiers, memory: Memory) -> list[list[str]]:
        m = require_map(memory, "l3mvn")
        lab = m.labels()
        have = np.flatnonzero(lab >= 0)
        out: list[list[str]] = [[] for _ in frontiers]
        if len(have) == 0 or not frontiers:
            return out
        vox = np.concatenate([f.voxels for f in frontiers])
        owner = np.concatenate([np.full(len(f.voxels), i) for i, f in enumerate(frontiers)])
        tree = cKDTree(m.origin + (vox + 0.5) * m.cell)
        radius = self.cfg.radius or 2.0 * self.scene.step_x
        d, j = tree.query(m.centres(have), distance_upper_bound=radius)
        near = np.isfinite(d)
        pairs = np.unique(np.stack([owner[j[near]], lab[have[near]]], axis=1), axis=0)
        for fi, ci in pairs:
            out[int(fi)].append(m.classes[int(ci)])
        return out

    def select(self, frontiers, costs: np.ndarray, obs: Observation, memory: Memory) -> int:
        classes = self.near_classes(frontiers, memory)
        scores = np.full(len(frontiers), self.cfg.default_score)
        asked = [i for i, c in enumerate(classes) if c and np.isfinite(costs[i])]
        if asked:
            q = FrontierScoreQuery(self.task.target_text, [classes[i] for i in asked], self.task.category)
            got = self.llm.ask(q, memory.counters)
            scores[asked] = np.asarray(got, float)
            memory.counters["frontier_queries"] += 1
        scores = np.where(np.isfinite(costs), scores, -np.inf)
        best = int(np.argmax(scores))
        if scores[best] >= self.cfg.threshold:
            memory.counters["frontier_by_score"] += 1
            return best
        order = np.argsort(costs, kind="stable")
        for i in order:
            if scores[i] >= self.cfg.low_threshold:
                memory.counters["frontier_by_low_score"] += 1
                return int(i)
        return int(order[0])
