"""What the baselines share: the mapping perceiver, target identification and lattice navigation.

Every baseline planner asks the same typed target-identification query as PRPSearcher each
step and stops when it says the target is in view, so the comparison isolates the search
strategy. Frontier planners (FBE, L3MVN, VLFM) differ only in how they pick a frontier.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from avos_core.config import check_ranges, one_of
from avos_core.errors import AvosError
from avos_core.interfaces import Memory, Perceiver, Planner
from avos_plugins.baselines.frontiers import ActionLattice, Frontier, cluster_frontiers, frontier_mask
from avos_nav.motion import in_bounds_moves, predict
from avos_core.types import Action, Decision, Observation, TaskView

from avos_plugins.baselines.mapping import CoarseMap, semantic_prompts
from avos_plugins.baselines.identify import candidates_from, identify_target


@dataclass
class MapConfig:
    """Options of the baseline mapping perceiver."""

    cell_xy: float = 0.0  # horizontal voxel size (m); 0: the scene's x_interval
    cell_z: float = 0.0  # vertical voxel size (m); 0: the scene's z_interval
    ray_columns: int = 40  # rays cast across the image width to carve free space (rows in proportion)
    sky_is_free: bool = True  # rays without a hit (sky, beyond the depth clip) carve free space to max depth
    segment: bool = False  # run the segmenter and keep per-voxel class counts (L3MVN, STMR)
    prompts: str = one_of("vocabulary", ("vocabulary", "related"))  # segmenter prompts: vocabulary (every class it knows) or related (related-semantics query)
    max_candidates: int = 8  # identification candidates: the largest detections of related classes (as PRPSearcher)

    def validate(self) -> None:
        check_ranges(self, {
            "cell_xy": (0, None, ">= 0 (metres; 0: the scene's x_interval)"),
            "cell_z": (0, None, ">= 0 (metres; 0: the scene's z_interval)"),
            "ray_columns": (1, None, ">= 1"), "max_candidates": (0, None, ">= 0 (0: none)")})


class MappingPerceiver(Perceiver):
    """Occupancy (unknown / free / occupied) and, optionally, per-voxel class labels."""

    name = "baseline_map"
    Config = MapConfig
    publishes = {
        "related": "E_s: classes related to the target",
        "prompts": "the segmenter's text prompts",
        "map": "CoarseMap (occupancy, semantics, frontiers)",
        "detections": "this step's Detections",
        "labels_image": "HxW indices into the map's classes for this view (-1: none)",
    }

    def __init__(self, cfg: Any, llm=None, segmenter=None):
        super().__init__(cfg, llm, segmenter)
        # what the stage is given is known when it is built: refused at start, never in an episode
        if cfg.segment and segmenter is None:
            raise AvosError("agent.perceiver.segment is true but no segmenter is configured (segmenter=gt)")
        if cfg.segment and llm is None:
            raise AvosError("agent.perceiver.segment is true but no llm is configured: the related semantics pick "
                            "the identification candidates (llm=offline or a litellm config)")

    def reset(self, task: TaskView, memory: Memory) -> None:
        s = task.scene
        memory.map = CoarseMap(s, self.cfg.cell_xy or s.x_interval, self.cfg.cell_z or s.z_interval,
                               self.cfg.ray_columns, self.cfg.sky_is_free)
        memory.prompts, memory.related, memory.candidates = [], [], []
        memory.detections, memory.labels_image = None, None
        if not self.cfg.segment:
            return
        # the related semantics are asked for every segmenting baseline: they pick the
        # identification candidates exactly as PRPSearcher's perceiver does
        memory.related = semantic_prompts("related", task, self.segmenter, self.llm, memory.counters)
        if self.cfg.prompts == "related":
            memory.prompts = list(memory.related)
        elif self.segmenter.vocabulary():
            memory.prompts = semantic_prompts("vocabulary", task, self.segmenter, self.llm, memory.counters)
        if memory.prompts:
            memory.map.set_classes(memory.prompts)

    def perceive(self, obs: Observation, memory: Memory) -> None:
        if not self.cfg.segment:
            memory.map.integrate(obs, None)
            return
        if not memory.prompts:
            # a segmenter that learns its classes from the sensor (gt) knows none before its first
            # frame: one call without prompts lets it read them, then its whole vocabulary is the prompt
            self.segmenter.segment(obs, [])
            memory.prompts = semantic_prompts("vocabulary", memory.task, self.segmenter, self.llm, memory.counters)
            memory.map.set_classes(memory.prompts)
        det = self.segmenter.segment(obs, memory.prompts)
        labels = det.label_image(memory.prompts).astype(np.int64)  # the more confident mask where two overlap
        memory.detections, memory.labels_image = det, labels
        memory.candidates = candidates_from(det, obs, set(memory.related), self.cfg.max_candidates)
        memory.map.integrate(obs, labels)


def require_map(memory: Memory, who: str) -> CoarseMap:
    m = getattr(memory, "map", None)
    if m is None:
        raise AvosError(f"{who} needs the baseline mapping perceiver (agent.perceiver.name: baseline_map)")
    return m


@dataclass
class NavConfig:
    """Options every baseline planner shares."""

    face_travel: bool = True  # turn toward sideways hops so the forward camera sees where the UAV flies
    edge_samples: int = 2  # points checked against known obstacles between two lattice nodes

    def validate(self) -> None:
        check_ranges(self, {"edge_samples": (0, None, ">= 0 (0: only the nodes)")})


class BaselinePlanner(Planner):
    """Target identification, refused-move bookkeeping and lattice navigation for the baselines."""

    needs = ("map",)  # the baseline_map perceiver's CoarseMap

    name = ""

    def reset(self, task: TaskView, memory: Memory) -> None:
        self.task = task
        self.scene = task.scene
        self.lattice = ActionLattice(task.scene, task.start_pose, self.cfg.edge_samples)
        self.prev: Optional[tuple[Any, Action]] = None
        self.target_image = task.load_target_image()

    def _note_refusal(self, obs: Observation, memory: Memory) -> None:
        if self.prev is None:
            return
        pose, action = self.prev
        if action in (Action.TURN_LEFT, Action.TURN_RIGHT, Action.STOP):
            return
        if np.linalg.norm(obs.pose.position - pose.position) < 1e-3:
            a = self.lattice.node_of(pose.position)
            b = self.lattice.node_of(predict(pose, action, self.scene).position)
            if a != b:
                self.lattice.mark_refused(a, b)
            memory.counters["refused_moves"] += 1

    def plan(self, obs: Observation, memory: Memory) -> Decision:
        self._note_refusal(obs, memory)
        if identify_target(self.llm, obs, self.task, self.target_image, memory):
            self.prev = None
            return Decision(Action.STOP, target_identified=True)
        action, info = self.choose(obs, memory)
        self.prev = (obs.pose, action)
        return Decision(action, info=info)

    def choose(self, obs: Observation, memory: Memory) -> tuple[Action, dict]:
        raise NotImplementedError

    # navigation helpers -------------------------------------------------------------------

    def paths(self, obs: Observation, memory: Memory) -> tuple[int, np.ndarray, np.ndarray]:
        m = require_map(memory, type(self).__name__)
        src = self.lattice.node_of(obs.pose.position)
        dist, pred = self.lattice.shortest_paths(src, m.blocked)
        return src, dist, pred

    def goal_nodes(self, points: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each point, the reachable lattice node nearest to it and its path cost (inf if none).

        The cost is the path length plus the straight remainder, so a goal inside an obstacle
        still ranks by how far the UAV must fly to get next to it.
        """
        pts = np.asarray(points, float).reshape(-1, 3)
        reach = np.flatnonzero(np.isfinite(dist))
        if len(reach) == 0 or len(pts) == 0:
            return np.full(len(pts), -1), np.full(len(pts), np.inf)
        pos = self.lattice.positions[reach]
        d2 = np.sum((pos[None, :, :] - pts[:, None, :]) ** 2, axis=2)
        best = np.argmin(d2, axis=1)
        nodes = reach[best]
        return nodes, dist[nodes] + np.sqrt(d2[np.arange(len(pts)), best])

    def move_clear(self, obs: Observation, action: Action, memory: Memory) -> bool:
        """A move stays in bounds, crosses no known obstacle and was never refused from here."""
        if action in (Action.TURN_LEFT, Action.TURN_RIGHT, Action.STOP):
            return True
        if action not in in_bounds_moves(obs.pose, self.scene):
            return False
        m = require_map(memory, type(self).__name__)
        end = predict(obs.pose, action, self.scene).position
        seg = obs.pose.position + np.linspace(0.2, 1.0, 4)[:, None] * (end - obs.pose.position)
        if m.blocked(seg).any():
            return False
        return (self.lattice.node_of(obs.pose.position), self.lattice.node_of(end)) not in self.lattice.refused

    def wander(self, obs: Observation, memory: Memory) -> Action:
        """No goal: fly forward while the way is known clear, otherwise turn left."""
        return Action.GO_FORWARD if self.move_clear(obs, Action.GO_FORWARD, memory) else Action.TURN_LEFT


@dataclass
class FrontierConfig(NavConfig):
    """Options shared by the frontier planners."""

    keep: int = 5  # keep this many of the largest frontier clusters (PONI: 5)
    min_size: int = 3  # drop frontier clusters with fewer voxels
    replan_every: int = 10  # choose a new frontier after this many steps even if it was not reached

    def validate(self) -> None:
        check_ranges(self, {"keep": (1, None, ">= 1 (clusters)"), "min_size": (0, None, ">= 0 (voxels)"),
                            "replan_every": (1, None, ">= 1 (steps)")})


class FrontierPlanner(BaselinePlanner):
    """Go to a chosen frontier over the action lattice; replan on arrival or every K steps."""

    def reset(self, task: TaskView, memory: Memory) -> None:
        super().reset(task, memory)
        self.goal: Optional[int] = None
        self.path: list[int] = []
        self.goal_age = 0

    def frontiers(self, memory: Memory) -> list[Frontier]:
        m = require_map(memory, type(self).__name__)
        mask = frontier_mask(m.free_grid(), m.unknown_grid())
        return cluster_frontiers(mask, m.origin, m.cell, self.cfg.min_size, self.cfg.keep)

    def select(self, frontiers: list[Frontier], costs: np.ndarray, obs: Observation, memory: Memory) -> int:
        """Index of the frontier to go to (costs are path lengths in metres, inf = unreachable)."""
        raise NotImplementedError

    def _follow(self, obs: Observation, memory: Memory, src: int) -> Optional[Action]:
        """The next action along the stored path, None when the UAV left it or the way is blocked."""
        if self.goal is None or src == self.goal or src not in self.path:
            return None
        hop = self.path[self.path.index(src) + 1]
        a = self.lattice.move_action(obs.pose, src, hop, self.cfg.face_travel)
        return a if self.move_clear(obs, a, memory) else None

    def choose(self, obs: Observation, memory: Memory) -> tuple[Action, dict]:
        src = self.lattice.node_of(obs.pose.position)
        info: dict = {}
        a = self._follow(obs, memory, src) if self.goal_age < self.cfg.replan_every else None
        if a is None:
            self.goal, self.path, self.goal_age = None, [], 0
            memory.counters["replans"] += 1
            _, dist, pred = self.paths(obs, memory)
            fr = self.frontiers(memory)
            if fr:
                nodes, costs = self.goal_nodes(np.stack([f.waypoint for f in fr]), dist)
                usable = (nodes >= 0) & (nodes != src) & np.isfinite(costs)
                if usable.any():
                    k = self.select(fr, np.where(usable, costs, np.inf), obs, memory)
                    if 0 <= k < len(fr) and usable[k]:
                        self.goal = int(nodes[k])
                        self.path = self.lattice.path(pred, src, self.goal)
                        info["frontier"] = fr[k].waypoint.round(1).tolist()
            a = self._follow(obs, memory, src)
        self.goal_age += 1
        if a is not None:
            return a, info
        memory.counters["wander_steps"] += 1
        return self.wander(obs, memory), info
