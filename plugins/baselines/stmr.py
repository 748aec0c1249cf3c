"""STMR (Gao et al. 2024) reproduced from its description, as the paper's authors did: masks of the
instruction-related classes projected into a top-down semantic map; a local window around the UAV
is given to the LLM as a small label matrix with landmark distances, and the LLM reasons step by
step to an action."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avos_plugins.baselines.queries import MatrixActionQuery
from avos_core.config import check_ranges
from avos_core.interfaces import Memory
from avos_nav.geometry import from_level_frame
from avos_nav.motion import pose_key, predict
from avos_core.types import Action, Observation, Pose

from avos_plugins.baselines.common import BaselinePlanner, NavConfig, require_map



def egocentric_direction(bearing_deg: np.ndarray) -> np.ndarray:
    """Names for bearings (degrees, positive = left of the heading)."""
    b = np.asarray(bearing_deg, float)
    a = np.abs(b)
    name = np.where(a <= 22.5, "ahead", np.where(a <= 67.5, "ahead-", np.where(a <= 112.5, "", np.where(a <= 157.5, "behind-", "behind"))))
    side = np.where(b > 0, "left", "right")
    return np.where((a <= 22.5) | (a > 157.5), name, np.char.add(name.astype(str), side))


@dataclass
class STMRConfig(NavConfig):
    """Options of the STMR planner."""

    window: int = 20  # the label matrix is window x window cells around the UAV (STMR: about 20x20)
    cell: float = 0.0  # metres per matrix cell; 0: step_x / 2
    max_landmarks: int = 10  # nearest landmark instances listed with distance, direction and top height (0: none)
    visit_radius: float = 20.0  # metres: matrix cells this near a past position are "visited" (the success radius)
    revisit_window: int = 16  # moves back to a pose of this many last steps are not offered (0: off)
    patience: int = 6  # a landmark listed this many steps without getting a cell nearer is given up (0: never)

    def validate(self) -> None:
        check_ranges(self, {
            "window": (4, 60, "4 to 60"), "cell": (0, None, ">= 0 (metres; 0: step_x / 2)"),
            "max_landmarks": (0, None, ">= 0"), "visit_radius": (0, None, ">= 0 (metres)"),
            "revisit_window": (0, None, ">= 0"), "patience": (0, None, ">= 0")})


class STMRPlanner(BaselinePlanner):
    """Top-down landmark matrix -> chain-of-thought matrix query -> action."""

    name = "stmr"
    Config = STMRConfig

    def reset(self, task, memory: Memory) -> None:
        super().reset(task, memory)
        self.trail: list[Pose] = []
        self.given_up: list[np.ndarray] = []  # xy of landmarks the UAV could not get near
        self.pursuits: dict[tuple, tuple[int, float]] = {}  # listed landmark cell -> (steps listed, first distance)

    def top_down(self, memory: Memory) -> tuple[np.ndarray, np.ndarray]:
        """Per map column: the label of the highest labelled voxel (-1 none), its top height, and the voxel states."""
        m = require_map(memory, "stmr")
        lab = m.labels().reshape(m.shape)
        has = lab >= 0
        k = m.shape[2] - 1 - np.argmax(has[:, :, ::-1], axis=2)
        top = np.take_along_axis(lab, k[..., None], axis=2)[..., 0]
        top = np.where(has.any(axis=2), top, -1)
        height = m.origin[2] + (k + 1) * m.cell[2]
        return top, height, m.state.reshape(m.shape)

    def matrix(self, obs: Observation, memory: Memory):
        m = require_map(memory, "stmr")
        n = self.cfg.window
        cell = self.cfg.cell or self.scene.step_x / 2.0
        top, height, state = self.top_down(memory)
        r, c = np.mgrid[0:n, 0:n]
        fwd = (n / 2.0 - r - 0.5) * cell
        left = (n / 2.0 - c - 0.5) * cell
        pts = from_level_frame(fwd, left, np.zeros_like(fwd), obs.pose)
        flat, ok = m.index(pts.reshape(-1, 3))
        ijk = np.stack(np.unravel_index(flat, m.shape), axis=1)
        lab = np.where(ok, top[ijk[:, 0], ijk[:, 1]], -1)
        tops = height[ijk[:, 0], ijk[:, 1]]
        occ = np.where(ok, state.reshape(-1)[flat] == 2, True)
        # the trail, so the model (like STMR's, which sees its history) need not revisit ground
        radius = self.cfg.visit_radius
        trail = np.asarray([p.position[:2] for p in self.trail] + self.given_up + [obs.pose.position[:2]], float)
        gap = np.min(np.sum((pts.reshape(-1, 3)[:, None, :2] - trail[None]) ** 2, axis=2), axis=1)
        visited = gap <= radius * radius
        codes = np.where(lab >= 0, (lab + 1).astype(str), np.where(occ, "#", np.where(visited, "*", ".")))
        codes = codes.reshape(n, n)
        centre = n // 2
        codes[centre, centre] = "U"
        used = np.unique(lab[lab >= 0])
        legend = {str(int(i) + 1): m.classes[int(i)] for i in used}
        # nearest landmark instance per class not yet visited, with distance and direction
        sel = np.flatnonzero((lab >= 0) & ~visited)
        marks: list[tuple[str, float, str, float]] = []
        xy: list[np.ndarray] = []
        if len(sel):
            d = np.hypot(fwd.ravel()[sel], left.ravel()[sel])
            b = np.degrees(np.arctan2(left.ravel()[sel], fwd.ravel()[sel]))
            names = egocentric_direction(b)
            order = np.argsort(d, kind="stable")
            seen = set()
            for i in order:
                if len(marks) >= self.cfg.max_landmarks:
                    break
                cls = m.classes[int(lab[sel[i]])]
                if cls in seen:
                    continue
                seen.add(cls)
                marks.append((cls, float(d[i]), str(names[i]), float(tops[sel[i]])))
                xy.append(pts.reshape(-1, 3)[sel[i], :2])
        return [list(row) for row in codes], legend, marks, cell, xy

    def _track(self, marks: list[tuple], xy: list[np.ndarray], cell: float) -> None:
        """Give up landmarks listed for `patience` steps that came no nearer (inside or behind an
        obstacle): they count as visited from then on, as a model would stop chasing them."""
        if not self.cfg.patience:
            return
        now = {}
        for m, p in zip(marks, xy):
            key = (round(float(p[0]) / cell), round(float(p[1]) / cell))
            steps, first = self.pursuits.get(key, (0, m[1]))
            if steps + 1 >= self.cfg.patience and m[1] > first - cell:
                self.given_up.append(np.asarray(p, float))
                continue
            now[key] = (steps + 1, first)
        self.pursuits = now

    def choose(self, obs: Observation, memory: Memory) -> tuple[Action, dict]:
        grid, legend, marks, cell, xy = self.matrix(obs, memory)
        self._track(marks, xy, cell)
        actions = [a for a in Action.moves() if self.move_clear(obs, a, memory)]
        # a model that remembers where it was does not fly a loop; without this the offline
        # answer circled an unreachable landmark cell between two poses for the whole episode
        recent = {pose_key(p) for p in self.trail[-self.cfg.revisit_window:]} if self.cfg.revisit_window else set()
        actions = [a for a in actions if pose_key(predict(obs.pose, a, self.scene)) not in recent] or actions
        q = MatrixActionQuery(self.task.target_text, grid, legend, marks, cell, actions, float(obs.pose.z),
                              self.task.category, self.prev[1] if self.prev else None)
        ans = self.llm.ask(q, memory.counters)
        memory.counters["landmarks_in_window"] += len(marks)
        self.trail.append(obs.pose)
        return ans.action, {"reasoning": ans.reasoning[-300:]}
