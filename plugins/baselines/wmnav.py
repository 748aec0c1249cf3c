"""WMNav (Nie et al. 2025) adapted to a forward camera, as the paper's authors did: a curiosity
value map over the voxel grid, initialised high; each step the VLM scores sectors of the current
view 0-10 and every voxel seen through a sector keeps min(old, score); the UAV heads for the
direction of highest remaining value; a planning call sets the subtask and says whether the
target is in view, and only then is the target-identification query asked."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avos_plugins.baselines.queries import DirectionScoreQuery, WMNavPlanQuery
from avos_core.config import check_ranges, one_of
from avos_core.errors import AvosError
from avos_core.interfaces import Memory, Reasoner
from avos_plugins.baselines.value import ValueMap
from avos_core.types import Action, Decision, Observation, TaskView

from avos_plugins.baselines.common import BaselinePlanner, NavConfig, require_map
from avos_plugins.baselines.identify import identify_target

COLUMN_NAMES = {1: ["ahead"], 2: ["ahead-left", "ahead-right"], 3: ["ahead-left", "ahead", "ahead-right"],
                4: ["far left", "ahead-left", "ahead-right", "far right"],
                5: ["far left", "ahead-left", "ahead", "ahead-right", "far right"]}
ROW_NAMES = {1: [""], 2: ["upper ", "lower "], 3: ["upper ", "middle ", "lower "]}


def sector_names(columns: int, rows: int) -> list[str]:
    """Sector names row by row from the top left, e.g. "upper ahead-left"."""
    return [f"{r}{c}" for r in ROW_NAMES[rows] for c in COLUMN_NAMES[columns]]


@dataclass
class CuriosityConfig:
    """Options of the WMNav curiosity-map reasoner."""

    sectors: int = one_of(3, COLUMN_NAMES)  # the view is cut into this many columns (1 to 5)
    rows: int = one_of(2, ROW_NAMES)  # ... and this many rows (1 to 3); each sector is scored 0-10, rows let the map tell above from below
    init_value: float = 10.0  # curiosity of a voxel never scored (WMNav: high, so unseen space attracts)

    def validate(self) -> None:
        check_ranges(self, {"init_value": (0, None, ">= 0 (the sector scores are 0..10)")})


class CuriosityReasoner(Reasoner):
    """Scores the view's sectors with the VLM and lowers the curiosity of what each sector showed."""

    name = "wmnav_curiosity"
    Config = CuriosityConfig
    needs = ("map",)
    publishes = {"curiosity": "ValueMap of the curiosity scores (None before the first view)",
                 "sector_scores": "this step's score per view sector", "sector_labels": "the classes seen in each sector"}

    def __init__(self, cfg, llm=None, segmenter=None):
        super().__init__(cfg, llm, segmenter)

    def reset(self, task: TaskView, memory: Memory) -> None:
        self.task = task
        self.target_image = task.load_target_image()
        memory.curiosity = None

    def reason(self, obs: Observation, memory: Memory) -> None:
        m = require_map(memory, "wmnav_curiosity")
        if memory.curiosity is None:
            memory.curiosity = ValueMap(m.shape, self.cfg.init_value)
        w, h = obs.intrinsics.width, obs.intrinsics.height
        nc, nr = self.cfg.sectors, self.cfg.rows
        cols = np.linspace(0, w, nc + 1).astype(int)
        rows = np.linspace(0, h, nr + 1).astype(int)
        boxes = [(rows[r], rows[r + 1], cols[c], cols[c + 1]) for r in range(nr) for c in range(nc)]
        crops = [obs.rgb[r0:r1, c0:c1] for r0, r1, c0, c1 in boxes]
        labels_img = getattr(memory, "labels_image", None)
        classes = getattr(m, "classes", [])
        labels = []
        for r0, r1, c0, c1 in boxes:
            if labels_img is None or not classes:
                labels.append([])
                continue
            ids = np.unique(labels_img[r0:r1, c0:c1])
            labels.append([classes[j] for j in ids if j >= 0])
        q = DirectionScoreQuery(self.task.target_text, self.target_image, obs.rgb, sector_names(nc, nr),
                                crops, labels, self.task.category)
        scores = np.asarray(self.llm.ask(q, memory.counters), float)
        memory.sector_scores = scores
        memory.sector_labels = labels
        idx = m.last_visible
        ci = np.clip(np.searchsorted(cols, m.last_columns, side="right") - 1, 0, nc - 1)
        ri = np.clip(np.searchsorted(rows, m.last_rows, side="right") - 1, 0, nr - 1)
        sector = ri * nc + ci
        memory.curiosity.minimum(idx, scores[sector])


@dataclass
class WMNavConfig(NavConfig):
    """Options of the WMNav planner."""

    radius: float = 0.0  # directions are valued over voxels within this distance (m); 0: 3 * step_x
    always_identify: bool = False  # ask the target-identification query every step, not only when the plan says visible
    vertical: bool = True  # also value Go Up / Go Down from the voxels ahead above / below the UAV's level
    commit_steps: int = 2  # after turning toward a direction, fly this many steps forward before choosing again (0: off)

    def validate(self) -> None:
        check_ranges(self, {"radius": (0, None, ">= 0 (metres; 0: 3 * step_x)"), "commit_steps": (0, None, ">= 0 (0: off)")})


DIRECTIONS = ("ahead", "left", "right", "behind", "up", "down")
_DIR_ACTION = {"ahead": Action.GO_FORWARD, "left": Action.TURN_LEFT, "right": Action.TURN_RIGHT,
               "behind": Action.TURN_LEFT, "up": Action.GO_UP, "down": Action.GO_DOWN}
_DIR_BEARING = {"ahead": 0.0, "left": 90.0, "right": -90.0, "behind": 180.0}


class WMNavPlanner(BaselinePlanner):
    """Best-valued direction from the curiosity map, then the planning query, then identification."""

    name = "wmnav"
    Config = WMNavConfig
    needs = ("curiosity",)  # the wmnav_curiosity reasoner's map (and, as every baseline planner, the map)
    publishes = {"wmnav_commit": "steps left flying forward after a turn toward a chosen direction"}

    def direction_values(self, obs: Observation, memory: Memory) -> dict[str, float]:
        m = require_map(memory, "wmnav")
        cur = memory.curiosity
        radius = self.cfg.radius or 3.0 * self.scene.step_x
        rel = m.all_centres - obs.pose.position
        horiz = np.hypot(rel[:, 0], rel[:, 1])
        near = (np.linalg.norm(rel, axis=1) <= radius)
        bearing = (np.degrees(np.arctan2(rel[:, 1], rel[:, 0])) - obs.pose.yaw + 180.0) % 360.0 - 180.0
        level = np.abs(rel[:, 2]) <= self.scene.step_z
        out = {}
        for d, b in _DIR_BEARING.items():
            diff = np.abs((bearing - b + 180.0) % 360.0 - 180.0)
            sel = near & level & (diff <= 45.0) & (horiz > 0.5 * m.cell[0])
            out[d] = cur.mean_over(np.flatnonzero(sel), cur.value.max())
        if self.cfg.vertical:
            # only the space ahead: the forward camera scores it, while the space straight above
            # or below the UAV is never in view and would keep its initial curiosity for ever
            ahead = np.abs((bearing + 180.0) % 360.0 - 180.0) <= 45.0
            above = near & ahead & (rel[:, 2] > 0.5 * self.scene.step_z)
            below = near & ahead & (rel[:, 2] < -0.5 * self.scene.step_z)
            out["up"] = cur.mean_over(np.flatnonzero(above), cur.value.max())
            out["down"] = cur.mean_over(np.flatnonzero(below), cur.value.max())
        return out

    def plan(self, obs: Observation, memory: Memory) -> Decision:
        self._note_refusal(obs, memory)
        if getattr(memory, "curiosity", None) is None:
            raise AvosError("planner wmnav needs the reasoner wmnav_curiosity (agent.reasoner.name: wmnav_curiosity)")
        values = self.direction_values(obs, memory)
        feasible = {d: v for d, v in values.items() if self.move_clear(obs, _DIR_ACTION[d], memory)}
        best = max(feasible, key=lambda d: (feasible[d], -DIRECTIONS.index(d)))
        # a turn lowers the curiosity of what comes into view, so the best direction moves on at once
        # and the UAV would spin in place: after a turn it first flies where it turned to
        commit = getattr(memory, "wmnav_commit", 0)
        if commit > 0 and "ahead" in feasible:
            best = "ahead"
        memory.wmnav_commit = max(0, commit - 1) if best == "ahead" else 0
        if best in ("left", "right", "behind"):
            memory.wmnav_commit = self.cfg.commit_steps
        labels = sorted({c for ls in getattr(memory, "sector_labels", []) for c in ls})
        plan = self.llm.ask(WMNavPlanQuery(self.task.target_text, self.target_image, obs.rgb, best, feasible[best], labels,
                                           category=self.task.category),
                            memory.counters)
        memory.counters["plan_says_visible"] += float(plan.target_visible)
        if (plan.target_visible or self.cfg.always_identify) and \
                identify_target(self.llm, obs, self.task, self.target_image, memory):
            self.prev = None
            return Decision(Action.STOP, target_identified=True, info={"subtask": plan.subtask})
        action = _DIR_ACTION[best]
        self.prev = (obs.pose, action)
        return Decision(action, info={"direction": best, "value": round(feasible[best], 2), "subtask": plan.subtask})
