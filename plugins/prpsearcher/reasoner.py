"""PRPSearcher reasoning: attraction A(c) per class, cognitive map C = A(S), denoising (eq. 8)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from avos_core.config import check_ranges
from avos_core.interfaces import Memory, Reasoner
from avos_nav.maps import visible_in_observation
from avos_plugins.prpsearcher.cognitive import CognitiveMap
from avos_core.queries import Candidate
from avos_nav.queries import candidate_from_detection
from avos_plugins.prpsearcher.queries import AttractionQuery
from avos_core.types import Observation, TaskView

from avos_plugins.prpsearcher.common import TIMINGS, timed


@dataclass
class ReasonerConfig:
    """Options of the PRPSearcher reasoner."""

    denoise: bool = True  # mark seen cells near the UAV as recognised (C' = 0 for good)
    recognition_factor: float = 1.9  # recognition distance = this x step_x (reference: 1.9)
    visibility_margin: Optional[float] = None  # metres a cell centre may lie behind the measured depth; None: half a cell diagonal
    requery_on_new_classes: bool = False  # ask the attraction again when the map gains classes (reference: once per task)
    max_candidates: int = 8  # candidate regions passed to the planning query (most attractive, then largest)

    def validate(self) -> None:
        check_ranges(self, {"recognition_factor": (0, None, ">= 0 (x step_x)"),
                            "visibility_margin": (0, None, ">= 0 metres, or null (half a cell diagonal)"),
                            "max_candidates": (0, None, ">= 0")})


class PRPReasoner(Reasoner):
    """Attraction from one LLM query per task; recognised cells drop to 0 for good."""

    name = "prpsearcher"
    Config = ReasonerConfig
    publishes = {"cognitive": "CognitiveMap C = A(S) with its recognised mask", "attraction": "class -> A(c)", **TIMINGS}

    def reset(self, task: TaskView, memory: Memory) -> None:
        self.task = task
        memory.cognitive = CognitiveMap(memory.semantic)
        self._asked: tuple[str, ...] = ()
        self._ask(memory)

    def _ask(self, memory: Memory) -> None:
        classes = tuple(memory.semantic.classes)
        if not classes or classes == self._asked:
            return
        q = AttractionQuery(classes, self.task.target_text, memory.target_image, self.task.category)
        scores = dict(self.llm.ask(q, memory.counters))
        memory.cognitive.set_attraction({**memory.cognitive.scores, **scores})
        memory.attraction = memory.cognitive.scores
        self._asked = classes

    def reason(self, obs: Observation, memory: Memory) -> None:
        with timed(memory, "cognitive_map"):
            if self.cfg.requery_on_new_classes:
                self._ask(memory)
            if self.cfg.denoise:
                self._denoise(obs, memory)
        # ranked here, after this step's attraction (the perceiver ranked by the previous step's)
        memory.candidates = self._candidates(obs, memory.detections, memory.attraction)

    def _candidates(self, obs: Observation, det, attraction: dict) -> list[Candidate]:
        """Detections as candidate regions: most attractive label first, then largest."""
        if len(det) == 0:
            return []
        areas = det.areas()
        attr = np.array([attraction.get(lbl, 0.0) for lbl in det.labels])
        return [candidate_from_detection(det, int(i), obs) for i in np.lexsort((-areas, -attr))[: self.cfg.max_candidates]]

    def _denoise(self, obs: Observation, memory: Memory) -> None:
        cog = memory.cognitive
        flat, c = cog.values()
        live = flat[c > 0]
        if len(live) == 0:
            return
        radius = self.cfg.recognition_factor * self.task.scene.step_x
        # only the slab of x-columns that can reach the sphere (one integer division per cell)
        # gets its centres computed; the sphere test below then decides as before
        g = cog.grid
        i = live // (g.shape[1] * g.shape[2])
        x = obs.pose.position[0]
        ilo = int(np.floor((x - radius - g.origin[0]) / g.cell[0])) - 1
        ihi = int(np.floor((x + radius - g.origin[0]) / g.cell[0])) + 1
        live = live[(i >= ilo) & (i <= ihi)]
        if len(live) == 0:
            return
        centres = cog.grid.center(live)
        p = obs.pose.position  # np.sum(... ** 2, axis=1) term by term, in its order: the same sums, faster
        near = ((centres[:, 0] - p[0]) ** 2 + (centres[:, 1] - p[1]) ** 2) + (centres[:, 2] - p[2]) ** 2 <= radius * radius
        if not np.any(near):
            return
        margin = self.cfg.visibility_margin
        if margin is None:
            margin = 0.5 * float(np.linalg.norm(cog.grid.cell))
        seen = visible_in_observation(np.compress(near, centres, axis=0), obs, margin)
        cog.recognise(live[near][seen])
        memory.counters["recognised_cells"] += int(seen.sum())
