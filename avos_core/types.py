"""Data that flows between the simulator, the runner and the agent stages.

World frame: ENU metres (x east, y north, z up, z = 0 on the ground). Yaw is in degrees,
0 faces +x and positive yaw turns left (counter-clockwise seen from above). Camera pitch is
in degrees, negative looks down. The camera frame is OpenCV's (x right, y down, z forward).
"""
from __future__ import annotations

import enum
import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Optional

import numpy as np


class Action(enum.Enum):
    """The CityAVOS action set, in the released code's order."""

    GO_UP = "Go Up"
    GO_DOWN = "Go Down"
    TURN_LEFT = "Turn Left"
    TURN_RIGHT = "Turn Right"
    GO_FORWARD = "Go Forward"
    GO_LEFT = "Go Left"
    GO_RIGHT = "Go Right"
    STOP = "Stop"

    @classmethod
    def moves(cls) -> tuple["Action", ...]:
        return tuple(a for a in cls if a is not cls.STOP)

    @classmethod
    def from_name(cls, text: str) -> "Action":
        key = " ".join(text.replace("_", " ").split()).lower()
        for a in cls:
            if a.value.lower() == key or a.name.lower() == key.replace(" ", "_"):
                return a
        raise ValueError(f"unknown action {text!r}; valid: {', '.join(a.value for a in cls)}")


@dataclass(frozen=True)
class Pose:
    """UAV camera pose in the world frame (see module docstring)."""

    x: float
    y: float
    z: float
    yaw: float = 0.0
    pitch: float = 0.0

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x, self.y, self.z], dtype=np.float64)

    def heading(self) -> np.ndarray:
        """Unit vector of the horizontal heading."""
        r = math.radians(self.yaw)
        return np.array([math.cos(r), math.sin(r), 0.0])

    def rotation(self) -> np.ndarray:
        """World-from-camera rotation; columns are the camera's x (right), y (down), z (forward). Read-only."""
        # kept on the instance: a step asks a pose for it dozens of times, and building it costs
        # more than most of the products it serves (the pose is frozen, so it never goes stale)
        R = self.__dict__.get("_rotation")
        if R is None:
            yw, pt = math.radians(self.yaw), math.radians(self.pitch)
            fwd = np.array([math.cos(pt) * math.cos(yw), math.cos(pt) * math.sin(yw), math.sin(pt)])
            right = np.array([math.sin(yw), -math.cos(yw), 0.0])
            R = np.stack([right, np.cross(fwd, right), fwd], axis=1)
            R.flags.writeable = False
            object.__setattr__(self, "_rotation", R)
        return R

    def moved(self, **changes: float) -> "Pose":
        return replace(self, **changes)


def normalize_yaw(yaw: float) -> float:
    """Map an angle in degrees into (-180, 180]."""
    y = math.fmod(yaw, 360.0)
    if y <= -180.0:
        y += 360.0
    elif y > 180.0:
        y -= 360.0
    return y


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera; the paper's defaults (640x480, fx = fy = 320: 90 degree HFOV)."""

    width: int = 640
    height: int = 480
    fx: float = 320.0
    fy: float = 320.0
    cx: float = 320.0
    cy: float = 240.0

    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], dtype=np.float64)

    def scaled(self, width: int, height: int) -> "Intrinsics":
        sx, sy = width / self.width, height / self.height
        return Intrinsics(width, height, self.fx * sx, self.fy * sy, self.cx * sx, self.cy * sy)


@dataclass(frozen=True)
class SceneInfo:
    """What an agent may know about a scene: its bounds, step sizes and map cell sizes."""

    scene_id: str
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_min: float
    z_max: float
    step_x: float = 10.0
    step_z: float = 5.0
    step_limit: int = 40
    x_interval: float = 5.0
    z_interval: float = 5.0
    x_interval_s: float = 1.0
    z_interval_s: float = 1.0

    @property
    def bounds_min(self) -> np.ndarray:
        return np.array([self.x_min, self.y_min, self.z_min], dtype=np.float64)

    @property
    def bounds_max(self) -> np.ndarray:
        return np.array([self.x_max, self.y_max, self.z_max], dtype=np.float64)

    def contains(self, p: np.ndarray | Pose) -> bool:
        q = p.position if isinstance(p, Pose) else np.asarray(p, dtype=np.float64)
        return bool(np.all(q >= self.bounds_min - 1e-6) and np.all(q <= self.bounds_max + 1e-6))

    @property
    def area_m2(self) -> float:
        return (self.x_max - self.x_min) * (self.y_max - self.y_min)


DIFFICULTIES = ("easy", "medium", "hard")
CATEGORIES = ("building", "vehicle", "shop", "billboard", "sign", "facility")


@dataclass(frozen=True)
class TaskView:
    """The agent's view of a task: everything a UAV is told, never where the target is.

    The target image arrives as pixels only: no file name (which could carry an object id, a
    seed or a scene), no path. `load_target_image()` gives a private copy.
    """

    id: str
    scene: SceneInfo
    difficulty: str
    target_text: str
    start_pose: Pose
    category: Optional[str] = None
    target_image: Optional[np.ndarray] = field(default=None, repr=False, compare=False, hash=False)

    def load_target_image(self) -> np.ndarray:
        """The target image as RGB uint8 HxWx3 (a copy: an agent may draw on it)."""
        if self.target_image is None:
            from avos_core.errors import AvosError

            raise AvosError(f"task {self.id}: its target image could not be read (check the task file with "
                            "avos-tasks validate)")
        return self.target_image.copy()


@dataclass(frozen=True)
class Task:
    """A CityAVOS task G = (id, scene, difficulty, image, text, target position, start pose)."""

    id: str
    scene: SceneInfo
    difficulty: str
    target_image_path: str
    target_text: str
    target_position: tuple[float, float, float]
    start_pose: Pose
    category: Optional[str] = None
    optimal_path_length: Optional[float] = None
    source: str = ""
    extras: dict[str, Any] = field(default_factory=dict, hash=False, compare=False)

    def view(self) -> TaskView:
        """What the agent is given: the target image read into pixels, no path, no extras."""
        from avos_core.errors import AvosError
        from avos_core.images import read_rgb

        try:
            image: Optional[np.ndarray] = read_rgb(self.target_image_path)
            image.flags.writeable = False
        except (AvosError, OSError):  # the message would name the file: the view says only that it is unreadable
            image = None
        return TaskView(
            id=self.id,
            scene=self.scene,
            difficulty=self.difficulty,
            target_text=self.target_text,
            start_pose=self.start_pose,
            category=self.category,
            target_image=image,
        )


@dataclass
class Segmentation:
    """A simulator's privileged ground-truth frame: per-pixel instance id and class id (-1 = none).

    Never part of an `Observation`: the runner hands it (`Simulator.privileged_frame()`) only to a
    segmenter whose class declares `privileged = True`, before each `Agent.act`. Instance ids are
    permuted per episode, so an id says nothing about which object is the target (or about the
    order objects were generated in).
    """

    instance: np.ndarray  # HxW int32
    semantic: np.ndarray  # HxW int32, index into `classes`
    classes: tuple[str, ...]
    pose: Optional[Pose] = None  # the view this frame belongs to (a privileged segmenter checks it)


@dataclass
class Observation:
    """One sensor reading, what a UAV has: RGB uint8 HxWx3, planar depth float32 metres, pose, intrinsics.

    Nothing else: no segmentation, no object ids (see `Segmentation`).
    """

    rgb: np.ndarray
    depth: np.ndarray
    pose: Pose
    intrinsics: Intrinsics
    max_depth: float = 100.0


@dataclass
class Detections:
    """What a segmenter returns (Grounded-SAM style): masks, boxes, labels, scores.

    The masks come in one of two forms. `masks`, N x H x W bool, holds any masks, overlapping or
    not (Grounded-SAM's). A segmenter whose masks never overlap (one detection per pixel at
    most, as a simulator's segmentation channel gives) hands over `index` instead, H x W
    integers: the detection each pixel belongs to, or -1. That form is N times smaller, and
    a busy city view has a hundred detections. Read the masks through the methods below,
    which answer the same for both forms.
    """

    masks: Optional[np.ndarray]  # N x H x W bool, or None when `index` is given
    boxes: np.ndarray  # N x 4 float (x0, y0, x1, y1)
    labels: list[str]
    scores: np.ndarray  # N float
    index: Optional[np.ndarray] = None  # H x W int: the detection of each pixel, -1 for none (masks that never overlap)

    def __post_init__(self) -> None:
        if (self.masks is None) == (self.index is None):
            raise ValueError("Detections: give exactly one of masks (N x H x W) and index (H x W)")

    @classmethod
    def empty(cls, height: int, width: int) -> "Detections":
        return cls(np.zeros((0, height, width), bool), np.zeros((0, 4)), [], np.zeros(0))

    def __len__(self) -> int:
        return len(self.labels)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the image the masks cover."""
        return tuple((self.masks.shape[1:] if self.index is None else self.index.shape))

    def mask(self, i: int) -> np.ndarray:
        """H x W bool mask of detection `i`."""
        return self.masks[i] if self.index is None else self.index == i

    def areas(self) -> np.ndarray:
        """Pixels of each detection's mask (N int64)."""
        if self.index is None:
            return np.count_nonzero(self.masks.reshape(len(self), -1), axis=1).astype(np.int64)
        return np.bincount(self.index.reshape(-1) + 1, minlength=len(self) + 1)[1:].astype(np.int64)

    def pixel_detection(self) -> np.ndarray:
        """H x W int64: the detection each pixel shows, -1 where none does. Where masks overlap,
        the higher score wins, and on equal scores the later detection."""
        if self.index is not None:  # it is that image already (a copy: callers may write to theirs)
            return self.index.astype(np.int64)
        return self._per_pixel(np.arange(len(self), dtype=np.int64))

    def label_image(self, classes: list[str]) -> np.ndarray:
        """H x W int32 image of indices into `classes`, -1 where nothing was detected. Labels not in
        `classes` paint nothing; where masks overlap, the higher score wins (the later on a tie)."""
        where = {c: i for i, c in enumerate(classes)}
        return self._per_pixel(np.array([where.get(lbl, -1) for lbl in self.labels], np.int32))

    def _per_pixel(self, values: np.ndarray) -> np.ndarray:
        """`values[k]` of the detection k each pixel shows (-1 where none does); a detection whose
        value is -1 paints nothing, so a less confident one under it shows through."""
        if self.index is not None:  # masks that never overlap: one lookup
            return np.concatenate([np.full(1, -1, values.dtype), values])[self.index + 1]
        out = np.full(self.shape, -1, values.dtype)
        for k in np.argsort(self.scores, kind="stable"):
            if values[k] >= 0:
                out[self.masks[k]] = values[k]
        return out


@dataclass(frozen=True)
class StepOutcome:
    """What the simulator reports after an action."""

    observation: Observation
    moved: bool
    refused: Optional[str] = None  # "collision" or "out_of_bounds" when the move was refused


@dataclass
class Decision:
    """What an agent decides in one step."""

    action: Action
    target_identified: bool = False
    info: dict[str, Any] = field(default_factory=dict)


@dataclass
class StepRecord:
    """One line of the per-step trace stored with an episode."""

    t: int
    action: str
    pose: list[float]
    moved: bool
    refused: Optional[str]
    identified: bool
    distance: float
    counters: dict[str, float]
    target_in_view: bool = False
    info: dict[str, Any] = field(default_factory=dict)  # the planner's Decision.info (PRPSearcher: its advice)


@dataclass
class EpisodeResult:
    """A finished (or failed) episode, as written to results.jsonl."""

    task_id: str
    scene_id: str
    difficulty: str
    category: Optional[str]
    agent: str
    protocol: str
    success: bool
    stopped: bool
    steps: int
    path_length: float
    optimal_path_length: Optional[float]
    spl: float
    final_distance: Optional[float]  # None for an episode that ended with an error
    target_visible_at_end: bool
    counters: dict[str, float]
    wall_time_s: float
    error: Optional[str] = None
    trace: list[dict[str, Any]] = field(default_factory=list)
    # the agent's segmenter read the simulator's ground truth (e.g. `gt`): not a method's own perception
    privileged_perception: bool = False
    # the evaluator's ground-truth account of the episode (runner.outcome; agents never see it)
    outcome: Optional[str] = None
    nearest_distance: Optional[float] = None
    first_within_step: Optional[int] = None
    first_seen_step: Optional[int] = None
    first_seen_near_step: Optional[int] = None
    # of wall_time_s, the simulator's and the agent's reset: a city loaded when the scene changes, and
    # what a benchmark of the flying must not scale with the number of episodes
    reset_time_s: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
