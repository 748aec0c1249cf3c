"""FBE: frontier-based exploration (Yamauchi 1997; PONI's nearest-frontier policy) in 3D,
and the paper's variant (fly forward to a boundary or obstacle, turn, random vertical moves)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avos_core.config import check_ranges, one_of
from avos_core.interfaces import Memory
from avos_core.types import Action, Observation, TaskView

from avos_plugins.baselines.common import BaselinePlanner, FrontierConfig, FrontierPlanner, NavConfig, require_map
from avos_plugins.baselines.rng import episode_rng


class FBEPlanner(FrontierPlanner):
    """Nearest frontier cluster by path length over the action lattice."""

    name = "fbe"
    Config = FrontierConfig

    def select(self, frontiers, costs: np.ndarray, obs: Observation, memory: Memory) -> int:
        return int(np.argmin(costs))


@dataclass
class FBEPaperConfig(NavConfig):
    """Options of the paper's FBE variant."""

    seed: int = 0  # episode randomness = f(seed, task id)
    vertical_prob: float = 0.2  # chance per step of a random Go Up / Go Down instead of the sweep move
    turn: str = one_of("left", ("left", "right"))  # which way to turn at a boundary or obstacle: left or right

    def validate(self) -> None:
        check_ranges(self, {"seed": (0, None, ">= 0"), "vertical_prob": (0, 1, "0..1", "a probability")})


class FBEPaperPlanner(BaselinePlanner):
    """Forward until the bounds or a known obstacle, then turn; random vertical moves in between."""

    name = "fbe_paper"
    Config = FBEPaperConfig

    def reset(self, task: TaskView, memory: Memory) -> None:
        super().reset(task, memory)
        self.rng = episode_rng(self.cfg.seed, task.id)

    def choose(self, obs: Observation, memory: Memory) -> tuple[Action, dict]:
        require_map(memory, "fbe_paper")
        if self.rng.random() < self.cfg.vertical_prob:
            vert = [a for a in (Action.GO_UP, Action.GO_DOWN) if self.move_clear(obs, a, memory)]
            if vert:
                return vert[int(self.rng.integers(len(vert)))], {"mode": "vertical"}
        if self.move_clear(obs, Action.GO_FORWARD, memory):
            return Action.GO_FORWARD, {"mode": "forward"}
        return (Action.TURN_LEFT if self.cfg.turn == "left" else Action.TURN_RIGHT), {"mode": "turn"}
