"""A small deterministic world for the core's own tests: axis-aligned boxes, exact depth and
segmentation, rendered with numpy ray-box intersection. Registered as the plugin `testkit`.

The segmentation is privileged, as in every simulator: `privileged_frame()`, never in the
observation."""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avos_nav.geometry import pixel_rays
from avos_core.hookspecs import hookimpl
from avos_core.config import DatasetConfig, result_neutral
from avos_core.interfaces import Dataset, Simulator
from avos_nav.motion import predict
from avos_core.tasks import load_task_file
from avos_core.types import Action, Intrinsics, Observation, Pose, SceneInfo, Segmentation, StepOutcome, Task

CLASSES = ("ground", "building", "car")
# (min corner, max corner, class index); instance id = row index + 1 (ground has id 0)
BOXES = np.array([
    [30, -10, 0, 40, 10, 20, 1],
    [-40, 20, 0, -25, 35, 12, 1],
    [10, 30, 0, 14, 32, 2, 2],
], dtype=float)


@dataclass
class BoxesConfig:
    """Options of the test simulator."""

    width: int = 64
    height: int = 48
    min_target_pixels: int = 3
    ids: list[int] = field(default_factory=list)  # instance id of each box (BOXES' rows); empty: row + 1
    fail_on_task: str = result_neutral("")  # raise in reset() for this task id (tests the error path)
    delay_s: float = result_neutral(0.0)  # sleep per step (lets tests kill a run mid-way)
    fail_at_step: int = result_neutral(0)  # raise in the N-th step() of every even-numbered task (mid-episode errors)


class BoxesSim(Simulator):
    name = "boxes"
    Config = BoxesConfig

    def __init__(self, cfg):
        super().__init__(cfg)
        self.intr = Intrinsics().scaled(cfg.width, cfg.height)
        self.pose = Pose(0, 0, 5)
        self.task = None

    def reset(self, task: Task) -> Observation:
        if task.id == self.cfg.fail_on_task:
            raise RuntimeError(f"boom on {task.id}")
        self.task, self.pose, self.steps = task, task.start_pose, 0
        return self.observe()

    def _cast(self, pose: Pose):
        _, _, rays = pixel_rays(self.intr)
        R = pose.rotation()
        dirs = rays.reshape(-1, 3) @ R.T
        o = pose.position
        n = len(dirs)
        depth_t = np.full(n, np.inf)
        inst = np.zeros(n, np.int32) - 1
        with np.errstate(divide="ignore", invalid="ignore"):
            # ground plane z = 0
            t = np.where(dirs[:, 2] < 0, -o[2] / dirs[:, 2], np.inf)
            hit = t < depth_t
            depth_t[hit], inst[hit] = t[hit], 0
            for i, b in enumerate(BOXES):
                t1 = (b[0:3] - o) / dirs
                t2 = (b[3:6] - o) / dirs
                tn = np.nanmax(np.minimum(t1, t2), axis=1)
                tf = np.nanmin(np.maximum(t1, t2), axis=1)
                ok = (tf >= np.maximum(tn, 0)) & (tn > 0) & (tn < depth_t)
                depth_t[ok], inst[ok] = tn[ok], i + 1
        planar = depth_t * 1.0  # rays have z_cam = 1, so the ray parameter is planar depth
        return planar.reshape(self.intr.height, self.intr.width), inst.reshape(self.intr.height, self.intr.width)

    def _ids(self, inst: np.ndarray) -> np.ndarray:
        """Row + 1 ids (ground 0) renumbered by the `ids` option."""
        if not self.cfg.ids:
            return inst
        lut = np.array([-1, 0, *self.cfg.ids], np.int32)
        return lut[inst + 1]

    def observe(self) -> Observation:
        depth, inst = self._cast(self.pose)
        sem = np.where(inst < 0, -1, np.where(inst == 0, 0, BOXES[np.clip(inst - 1, 0, None), 6].astype(int)))
        rgb = np.zeros((*depth.shape, 3), np.uint8)
        palette = np.array([[90, 90, 90], [200, 180, 150], [200, 30, 30]], np.uint8)
        rgb[sem >= 0] = palette[sem[sem >= 0]]
        rgb[sem < 0] = (135, 190, 235)
        d = np.minimum(np.where(np.isfinite(depth), depth, 100.0), 100.0).astype(np.float32)
        self._seg = Segmentation(self._ids(inst), sem.astype(np.int32), CLASSES, self.pose)
        return Observation(rgb, d, self.pose, self.intr)

    ground_truth = True

    def privileged_frame(self) -> Segmentation:
        return self._seg

    def _blocked(self, a: np.ndarray, b: np.ndarray) -> bool:
        for s in np.linspace(0, 1, 11):
            p = a + s * (b - a)
            if p[2] < 0.5 or np.any(np.all((p >= BOXES[:, 0:3] - 0.5) & (p <= BOXES[:, 3:6] + 0.5), axis=1)):
                return True
        return False

    def step(self, action: Action) -> StepOutcome:
        if self.cfg.delay_s:
            time.sleep(self.cfg.delay_s)
        self.steps += 1
        if self.cfg.fail_at_step and self.steps >= self.cfg.fail_at_step and int(self.task.id) % 2 == 0:
            raise RuntimeError(f"boom at step {self.steps} of {self.task.id}")
        new = predict(self.pose, action, self.task.scene)
        if not self.task.scene.contains(new):
            return StepOutcome(self.observe(), False, "out_of_bounds")
        if self._blocked(self.pose.position, new.position):
            return StepOutcome(self.observe(), False, "collision")
        self.pose = new
        return StepOutcome(self.observe(), True)

    def target_visible(self) -> bool:
        _, inst = self._cast(self.pose)
        tid = int(self.task.extras.get("target_instance", 3))
        return int(np.sum(self._ids(inst) == tid)) >= self.cfg.min_target_pixels


@dataclass
class BoxesTasksConfig(DatasetConfig):
    """Options of the test dataset (a task file in the CityAVOS format)."""

    path: str = ""


class BoxesTasks(Dataset):
    name = "boxes_tasks"
    Config = BoxesTasksConfig

    def load(self) -> list[Task]:
        return load_task_file(self.cfg.path).tasks


def write_task_file(directory: Path, n: int = 6) -> Path:
    """A task file in the extended CityAVOS format (ENU frame) plus its scenes.json."""
    directory.mkdir(parents=True, exist_ok=True)
    scenes = [{"scene_id": "b1", "x_min": -50, "x_max": 50, "y_min": -50, "y_max": 50, "z_min": 1, "z_max": 30,
               "x_interval": 5, "z_interval": 5, "x_interval_s": 1, "z_interval_s": 1, "step_x": 10, "step_z": 5,
               "step_all": 12}]
    (directory / "scenes.json").write_text(json.dumps(scenes))
    img = directory / "target.png"
    import cv2

    cv2.imwrite(str(img), np.full((8, 8, 3), 30, np.uint8))
    diffs = ["easy", "medium", "hard"]
    cats = ["vehicle", "building", "vehicle"]
    tasks = []
    for i in range(n):
        tasks.append({
            "mission_id": str(i + 1), "scene_id": "b1", "mission_grade": str(i % 3 + 1),
            "initial_pos": [0, 0, 5, -20, 0, 90 * (i % 4)], "target_pos": [12, 31, 1],
            "target_text": "a red car", "target_image_path": "target.png", "frame": "enu",
            "category": cats[i % 3], "difficulty": diffs[i % 3], "optimal_path_length": 30.0,
        })
    path = directory / "tasks.json"
    path.write_text(json.dumps(tasks))
    return path


@hookimpl
def register_simulators(register):
    register(BoxesSim)


@hookimpl
def register_datasets(register):
    register(BoxesTasks)


@hookimpl
def config_search_path():
    return "file://" + str(Path(__file__).resolve().parent.parent / "conf")
