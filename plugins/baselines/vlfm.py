"""VLFM (Yokoyama et al. 2024) in 3D: a value map filled from target/view similarity over the visible
cone with cos^2 confidence weighting; frontiers are scored by the values on them."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avos_plugins.baselines.queries import ViewValueQuery
from avos_core.interfaces import Memory, Reasoner
from avos_plugins.baselines.value import ValueMap, view_confidence
from avos_core.types import Observation, TaskView

from avos_plugins.baselines.common import FrontierConfig, FrontierPlanner, require_map


@dataclass
class VLFMValueConfig:
    """Options of the VLFM value-map reasoner."""

    use_confidence: bool = True  # weight each cell by cos^2 of its off-axis angle; false: every visible cell weighs 1


class VLFMValueReasoner(Reasoner):
    """Each step: one similarity score for the view, fused into every voxel the view's rays crossed."""

    name = "vlfm_value"
    Config = VLFMValueConfig
    needs = ("map",)
    publishes = {"value_map": "ValueMap of the view-value scores (None before the first view)",
                 "view_value": "this step's view value"}

    def reset(self, task: TaskView, memory: Memory) -> None:
        self.task = task
        self.target_image = task.load_target_image()
        memory.value_map = None

    def reason(self, obs: Observation, memory: Memory) -> None:
        m = require_map(memory, "vlfm_value")
        if memory.value_map is None:
            memory.value_map = ValueMap(m.shape)
        s = float(self.llm.ask(ViewValueQuery(self.task.target_text, self.target_image, obs.rgb, self.task.category), memory.counters))
        memory.view_value = s
        idx = m.last_visible
        cols = m.last_columns
        conf = view_confidence(cols, obs.intrinsics) if self.cfg.use_confidence else np.ones(len(cols))
        memory.value_map.fuse(idx, s, conf)


@dataclass
class VLFMConfig(FrontierConfig):
    """Options of the VLFM planner."""

    replan_every: int = 3  # VLFM re-scores frontiers often as the value map changes


class VLFMPlanner(FrontierPlanner):
    """Go to the frontier whose voxels carry the highest mean value (nearest among ties)."""

    name = "vlfm"
    Config = VLFMConfig

    def select(self, frontiers, costs: np.ndarray, obs: Observation, memory: Memory) -> int:
        vm = getattr(memory, "value_map", None)
        if vm is None:
            return int(np.argmin(costs))
        m = require_map(memory, "vlfm")
        vals = np.array([vm.mean_over(np.ravel_multi_index(tuple(f.voxels.T), m.shape)) for f in frontiers])
        vals = np.where(np.isfinite(costs), vals, -np.inf)
        top = np.flatnonzero(vals >= vals.max() - 1e-6)
        memory.counters["frontier_value"] += float(vals.max())
        return int(top[np.argmin(costs[top])])
