"""The `citysim` simulator: a procedural city, ray-cast sensors, swept moves, the success oracle.

Observations carry what a UAV has (RGB, depth, pose, intrinsics). The instance and class ids
of the view are privileged: `privileged_frame()` gives them, with the instance ids permuted by
a per-episode seeded permutation (so no id, nor the order ids were generated in, tells which
object is the target), and the runner hands that frame only to a privileged segmenter.
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict
from dataclasses import dataclass
from typing import Optional

import numpy as np

from avos_core.config import check_ranges, one_of, result_neutral
from avos_core.errors import AvosError
from avos_core.interfaces import Simulator
from avos_nav.motion import predict
from avos_core.types import Action, Intrinsics, Observation, Pose, Segmentation, StepOutcome, Task
from avos_plugins.citysim.builder import build_city
from avos_plugins.citysim.city import VOCABULARY, City
from avos_plugins.citysim.render import MAX_DEPTH, Renderer
from avos_plugins.citysim.raster import RENDERERS, make_renderer, unavailable
from avos_plugins.citysim.scenes import SCENES, scene_info


@dataclass
class CitySimConfig:
    """Options of the embedded city simulator."""

    width: int = 640  # image width in pixels (intrinsics scale with the paper's 640x480)
    height: int = 480  # image height in pixels
    min_target_pixels: int = 50  # oracle: unoccluded target pixels needed (at width x height) for "visible"
    clearance: float = 0.5  # metres a move must keep from every surface, else it is refused as a collision
    seed: int = 0  # scene seed for citysim tasks whose scene_seed is null
    shadows: bool = False  # sun shadows (ray caster: one more ray per lit pixel, about 1.6x the frame time; raster: a shadow map)
    renderer: str = one_of("raster", RENDERERS)  # raster: OpenGL (moderngl, EGL; llvmpipe on a CPU), ~3x faster; raycast: Open3D (docs/citysim.md)
    threads: int = result_neutral(0)  # renderer threads (0: all cores; raster: llvmpipe's, set by the first renderer of a process)
    frame_cache: int = result_neutral(8)  # frames kept for poses flown again (refused moves, turning back); 0: off

    def validate(self) -> None:
        check_ranges(self, {
            "width": (8, None, ">= 8 (pixels)"), "height": (8, None, ">= 8 (pixels)"),
            "min_target_pixels": (1, None, ">= 1"), "clearance": (0, None, ">= 0 (metres)"),
            "seed": (0, None, ">= 0"), "threads": (0, None, ">= 0 (0: all cores)"),
            "frame_cache": (0, None, ">= 0 (0: off)")})


def task_seed(task: Task, default: int) -> Optional[int]:
    """The scene seed of a citysim task, or None when the task is not a citysim task."""
    ex = task.extras or {}
    if "scene_seed" not in ex and not str(ex.get("scene_spec") or "").startswith("citysim"):
        return None
    seed = ex.get("scene_seed")
    return int(default if seed is None else seed)


class CitySim(Simulator):
    """Flies the UAV through `build_city(task.scene.scene_id, scene_seed)`."""

    name = "citysim"
    Config = CitySimConfig

    def __init__(self, cfg: CitySimConfig):
        super().__init__(cfg)
        # the environment (an OpenGL context), not the config value: checked when built, at start
        if cfg.renderer == "raster" and unavailable():
            raise AvosError(f"simulator.renderer=raster: {unavailable()} (install the system packages with `make setup`, "
                            "or run with simulator.renderer=raycast)")
        self.intr = Intrinsics().scaled(cfg.width, cfg.height)
        self.city: Optional[City] = None
        self.renderer: Optional[Renderer] = None
        self.task: Optional[Task] = None
        self.pose: Optional[Pose] = None
        self.target_id: Optional[int] = None
        self._last: Optional[tuple[Pose, np.ndarray, np.ndarray]] = None  # instance and class images of the last view
        self._perm: Optional[np.ndarray] = None  # this episode's instance id permutation, as a lookup at id + 1
        self._frames: "OrderedDict[Pose, tuple]" = OrderedDict()  # exact pose -> read-only frame, newest last

    def check_task(self, task: Task) -> Optional[str]:
        if task_seed(task, self.cfg.seed) is None:
            return (f"task {task.id} is not a citysim task (no scene_seed; e.g. a published EmbodiedCity task): "
                    "run it with simulator=airsim")
        if str(task.scene.scene_id) not in SCENES:
            return f"task {task.id}: citysim has no scene {task.scene.scene_id!r}; valid: {', '.join(SCENES)}"
        return None

    def reset(self, task: Task) -> Observation:
        why = self.check_task(task)
        if why:
            raise AvosError(why)
        city = build_city(str(task.scene.scene_id), task_seed(task, self.cfg.seed))
        if self.city is not city:
            self.city = city
            self.renderer = make_renderer(self.cfg.renderer, city, self.intr, nthreads=self.cfg.threads,
                                          shadows=self.cfg.shadows)
            self._frames.clear()
        self.task = task
        sc = task.scene
        finite = np.all(np.isfinite([sc.x_min, sc.x_max, sc.y_min, sc.y_max, sc.z_min, sc.z_max]))
        # a task file without scene records still flies in the scene's documented bounds
        self.scene = sc if finite else scene_info(str(sc.scene_id))
        tid = task.extras.get("target_id")
        if tid is not None:
            self.target_id = city.object(int(tid)).id
        else:
            targets = tuple(c for c in VOCABULARY if c not in ("road", "sidewalk", "lawn", "parking lot", "pole", "tree"))
            self.target_id = city.nearest_object(task.target_position, targets).id
        self._perm = self._permutation(task, city)
        self.pose = task.start_pose
        return self.observe()

    def _permutation(self, task: Task, city: City) -> np.ndarray:
        """A lookup table (index id + 1, so -1 stays -1) of a permutation of the city's ids, seeded by
        the simulator seed, the scene, its city seed and the task id: not by the target."""
        n = 1 + max([o.id for o in city.objects] + [int(getattr(city, "outskirts_id", -1)), 0])
        key = f"citysim-ids:{self.cfg.seed}:{task.scene.scene_id}:{city.seed}:{task.id}"
        rng = np.random.default_rng(int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little"))
        lut = np.full(n + 1, -1, np.int32)
        lut[1:] = rng.permutation(n).astype(np.int32)
        return lut

    def observe(self) -> Observation:
        assert self.renderer is not None and self.pose is not None, "call reset() first"
        rgb, depth, inst, sem = self._frame(self.pose)
        self._last = (self.pose, inst, sem)
        return Observation(rgb, depth, self.pose, self.intr, max_depth=MAX_DEPTH)

    ground_truth = True

    def privileged_frame(self) -> Optional[Segmentation]:
        """The current view's instance ids (this episode's permutation) and class ids; for a
        privileged segmenter only (the runner hands it over; no stage ever receives it)."""
        assert self._last is not None and self._perm is not None, "call reset() first"
        pose, inst, sem = self._last
        return Segmentation(np.take(self._perm, inst + 1), sem, VOCABULARY, pose)

    def _frame(self, pose: Pose) -> tuple:
        """The rendered frame at exactly `pose`, from the cache when flown there lately.

        Frames are the same bits either way; they are read-only so no agent can change a cached one.
        """
        hit = self._frames.get(pose)
        if hit is not None:
            self._frames.move_to_end(pose)
            return hit
        frame = self.renderer.render(pose)
        if self.cfg.frame_cache:
            for a in frame:
                a.flags.writeable = False
            self._frames[pose] = frame
            while len(self._frames) > self.cfg.frame_cache:
                self._frames.popitem(last=False)
        return frame

    def step(self, action: Action) -> StepOutcome:
        assert self.task is not None and self.pose is not None and self.city is not None, "call reset() first"
        scene = self.scene
        new = predict(self.pose, action, scene)
        refused = None
        if action is not Action.STOP and not np.allclose(new.position, self.pose.position):
            if not scene.contains(new):
                refused = "out_of_bounds"
            elif self.city.move_blocked(self.pose.position, new.position, self.cfg.clearance):
                refused = "collision"
        moved = refused is None and new != self.pose
        if refused is None:
            self.pose = new
        return StepOutcome(self.observe(), moved, refused)

    def target_visible(self) -> bool:
        """At least `min_target_pixels` pixels of the target are the first hit of their ray."""
        assert self.renderer is not None and self.pose is not None
        if self._last is not None and self._last[0] == self.pose:
            inst = self._last[1]
        else:
            inst = self.renderer.instance(self.pose)
        return int(np.count_nonzero(inst == self.target_id)) >= self.cfg.min_target_pixels

    def target_pixels(self) -> int:
        assert self.renderer is not None and self.pose is not None
        return self.renderer.count_visible(self.pose, self.target_id)

    def close(self) -> None:
        self._frames.clear()
        self.renderer = None
        self.city = None
