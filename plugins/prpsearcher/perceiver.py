"""PRPSearcher perception: related semantics E_s, prompted segmentation, back-projection,
the dynamic voxel semantic map (eq. 5) and the occupancy map."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from avos_core.config import POSITIVE, check_ranges, one_of
from avos_core.errors import AvosError
from avos_nav.geometry import backproject
from avos_core.interfaces import Memory, Perceiver
from avos_nav.maps import OccupancyMap, SemanticMap, VoxelGrid
from avos_nav.queries import RelatedSemanticsQuery
from avos_core.types import CATEGORIES, Observation, TaskView

from avos_plugins.prpsearcher.common import TIMINGS, timed

PROMPT_MODES = ("object_centric", "free", "human_design")


@dataclass
class PerceiverConfig:
    """Options of the PRPSearcher perceiver."""

    prompt_mode: str = one_of("object_centric", PROMPT_MODES)  # object_centric (E_s), free (all segmenter classes), human_design (category labels)
    human_design_labels: list[str] = field(default_factory=lambda: list(CATEGORIES))  # prompts of human_design
    min_classes: int = 3  # E_s size asked for
    max_classes: int = 10  # E_s size asked for
    cell_xy: Optional[float] = None  # semantic cell, metres; None: the scene's x_interval_s (1 m)
    cell_z: Optional[float] = None  # semantic cell height; None: the scene's z_interval_s
    map_margin: float = 20.0  # metres the maps extend past the flight bounds (targets stand near the edge)
    depth_stride: int = 4  # back-project every n-th pixel into the semantic map
    count_background: bool = False  # False: argmax over E_s only (paper eq. 5); True: undetected pixels vote too
    occupancy_cell: float = 2.0  # occupancy voxel size, metres
    occupancy_stride: int = 4  # pixels per occupied-hit sample
    free_stride: int = 24  # pixels per free-space ray

    def validate(self) -> None:
        check_ranges(self, {
            "min_classes": (1, None, ">= 1"), "max_classes": (max(1, self.min_classes), None, f">= min_classes ({self.min_classes})"),
            "cell_xy": (POSITIVE, None, "> 0 metres, or null (the scene's)"),
            "cell_z": (POSITIVE, None, "> 0 metres, or null (the scene's)"), "map_margin": (0, None, ">= 0 metres"),
            "depth_stride": (1, None, ">= 1 pixel"), "occupancy_cell": (POSITIVE, None, "> 0 metres"),
            "occupancy_stride": (1, None, ">= 1 pixel"), "free_stride": (1, None, ">= 1 pixel")})


class PRPPerceiver(Perceiver):
    """Builds E_s once per task, then per step segments, back-projects and updates the maps."""

    name = "prpsearcher"
    Config = PerceiverConfig
    publishes = {
        "target_image": "the task's target image, RGB (read once per episode)",
        "related": "E_s: the classes related to the target (object_centric prompts), else []",
        "prompts": "the segmenter's text prompts",
        "semantic": "SemanticMap of the prompted classes",
        "occupancy": "OccupancyMap of what the depth sensor saw",
        "trajectory": "list of poses flown, this step's last",
        "detections": "this step's Detections",
        "points": "this step's back-projected depth points (N x 3, world)",
        **TIMINGS,
    }

    def __init__(self, cfg: PerceiverConfig, llm=None, segmenter=None):
        super().__init__(cfg, llm, segmenter)
        # what the stage is given is known when it is built: refused at start, never in an episode
        if segmenter is None:
            raise AvosError("agent 'prpsearcher' needs a segmenter (set segmenter=gt)")
        if llm is None:
            raise AvosError("agent 'prpsearcher' needs an llm (set llm=offline or a chat model)")
        if cfg.prompt_mode == "free" and not segmenter.vocabulary():
            raise AvosError("prompt_mode=free needs a segmenter that lists its vocabulary (segmenter.classes)")

    def reset(self, task: TaskView, memory: Memory) -> None:
        s = task.scene
        memory.target_image = task.load_target_image()
        vocab = tuple(self.segmenter.vocabulary())
        if self.cfg.prompt_mode == "object_centric":
            q = RelatedSemanticsQuery(task.target_text, memory.target_image, task.category,
                                      self.cfg.min_classes, self.cfg.max_classes, vocab)
            related = list(self.llm.ask(q, memory.counters))
            prompts = related
        elif self.cfg.prompt_mode == "free":
            related, prompts = [], list(vocab)
            if not prompts:
                raise AvosError("prompt_mode=free needs a segmenter that lists its vocabulary (segmenter.classes)")
        else:
            related, prompts = [], list(self.cfg.human_design_labels)
        memory.related, memory.prompts = related, prompts
        cell_xy = self.cfg.cell_xy or s.x_interval_s
        cell_z = self.cfg.cell_z or s.z_interval_s
        grid = VoxelGrid.from_scene(s, cell_xy, cell_z, margin=self.cfg.map_margin)
        memory.semantic = SemanticMap(grid, prompts, self.cfg.count_background)
        occ_grid = VoxelGrid.from_scene(s, self.cfg.occupancy_cell, self.cfg.occupancy_cell, margin=self.cfg.map_margin)
        memory.occupancy = OccupancyMap(occ_grid, self.cfg.occupancy_stride, self.cfg.free_stride)
        memory.trajectory = []

    def perceive(self, obs: Observation, memory: Memory) -> None:
        memory.trajectory.append(obs.pose)
        with timed(memory, "segment"):
            det = self.segmenter.segment(obs, memory.prompts)
        with timed(memory, "backproject"):
            pts, flat_px = backproject(obs.depth, obs.intrinsics, obs.pose, self.cfg.depth_stride, obs.max_depth)
        with timed(memory, "semantic_update"):
            sem = memory.semantic
            index = [sem.add_class(lbl) for lbl in det.labels]
            labels = np.full(len(flat_px), -1, np.int64)
            if len(det):
                best = det.pixel_detection().reshape(-1)[flat_px]  # the more confident mask where two overlap
                hit = best >= 0
                labels[hit] = np.asarray(index, np.int64)[best[hit]]
            sem.update(pts, labels)
        with timed(memory, "occupancy_update"):
            memory.occupancy.update(obs)
        memory.detections = det
        memory.points = pts

    def finish(self, memory: Memory) -> None:
        if memory.dump_dir is not None and hasattr(memory, "semantic"):
            memory.semantic.write_ply(memory.dump_dir / "semantic_map.ply")
