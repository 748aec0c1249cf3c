"""RE baseline: a random feasible action each step until the target check says stop."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from avos_nav.geometry import backproject, segment_blocked
from avos_core.config import check_ranges
from avos_core.hookspecs import hookimpl
from avos_core.identify import identify_target
from avos_core.interfaces import Memory, Planner
from avos_nav.motion import in_bounds_moves, predict
from avos_core.types import Action, Decision, Observation, TaskView


def episode_rng(seed: int, task_id: str) -> np.random.Generator:
    """A generator that depends only on the configured seed and the task id."""
    digest = hashlib.sha256(f"{seed}:{task_id}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


@dataclass
class RandomConfig:
    """Options of the RE planner."""

    seed: int = 0  # episode randomness = f(seed, task id)
    clearance: float = 1.5  # metres kept from any point seen in the current depth image
    depth_stride: int = 8  # back-project every n-th pixel for the obstacle check
    identify: bool = True  # ask the target-identification query each step (needs an llm) and stop on yes

    def validate(self) -> None:
        check_ranges(self, {"seed": (0, None, ">= 0"), "clearance": (0, None, ">= 0 (metres)"),
                            "depth_stride": (1, None, ">= 1 (pixels)")})


class RandomPlanner(Planner):
    """Picks a random move among those inside the scene bounds and not into a seen obstacle."""

    name = "random"
    Config = RandomConfig

    def reset(self, task: TaskView, memory: Memory) -> None:
        self.rng = episode_rng(self.cfg.seed, task.id)
        self.scene = task.scene
        self.target_image = task.load_target_image() if self.cfg.identify and self.llm is not None else None

    def feasible(self, obs: Observation) -> list[Action]:
        pts, _ = backproject(obs.depth, obs.intrinsics, obs.pose, self.cfg.depth_stride, obs.max_depth)
        start = obs.pose.position
        out = []
        for a in in_bounds_moves(obs.pose, self.scene):
            end = predict(obs.pose, a, self.scene).position
            if a in (Action.TURN_LEFT, Action.TURN_RIGHT) or not segment_blocked(pts, start, end, self.cfg.clearance):
                out.append(a)
        return out

    def plan(self, obs: Observation, memory: Memory) -> Decision:
        if self.target_image is not None and identify_target(self.llm, obs, memory.task, self.target_image, memory):
            return Decision(Action.STOP, target_identified=True)
        options = self.feasible(obs) or [Action.TURN_LEFT]
        action = options[int(self.rng.integers(len(options)))]
        memory.counters["infeasible_moves"] += len(Action.moves()) - len(options)
        return Decision(action)


@hookimpl
def register_planners(register):
    register(RandomPlanner)


@hookimpl
def config_search_path():
    return "pkg://avos_plugins.re.conf"  # this method's agent configs, prompts and experiments
