"""The action lattice of a scene and the shortest collision-free path on it.

Moves translate by `step_x` (forward, left, right along the heading) or `step_z` (up, down);
turns cost no distance. The metre-shortest path between positions therefore ignores the yaw
(a backward move is a free turn plus a sideways move) and is a shortest path on the 6-connected
position grid with edge lengths step_x and step_z. Both are whole multiples of one unit (their
gcd), so a bucketed breadth-first search (Dial's algorithm) is exact: one numpy pass per bucket,
all of the bucket's outgoing moves checked against the city in one vectorised call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from avos_core.types import Action, SceneInfo

# (di, dj, dk) of the six moves and their heading index (0: +x, 1: +y, 2: -x, 3: -y; None: vertical)
DIRS = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
HEADING = (0, 1, 2, 3, None, None)
OPPOSITE = np.array([2, 3, 0, 1, 5, 4])
YAWS = (0.0, 90.0, 180.0, -90.0)  # ENU yaw of heading index 0..3


class Lattice:
    """Positions reachable from a start on the lattice: a grid centred on the scene's centre
    horizontally and starting at z_min vertically, clipped to the scene bounds."""

    def __init__(self, info: SceneInfo):
        self.info = info
        sx, sz = float(info.step_x), float(info.step_z)
        cx, cy = (info.x_min + info.x_max) / 2, (info.y_min + info.y_max) / 2
        hx = math.floor((info.x_max - cx) / sx + 1e-9)
        hy = math.floor((info.y_max - cy) / sx + 1e-9)
        self.xs = cx + sx * np.arange(-hx, hx + 1)
        self.ys = cy + sx * np.arange(-hy, hy + 1)
        self.zs = info.z_min + sz * np.arange(0, math.floor((info.z_max - info.z_min) / sz + 1e-9) + 1)
        self.shape = (len(self.xs), len(self.ys), len(self.zs))
        self.n = int(np.prod(self.shape))
        i, j, k = np.unravel_index(np.arange(self.n), self.shape)
        self.ijk = np.stack([i, j, k], axis=1)
        self.positions = np.stack([self.xs[i], self.ys[j], self.zs[k]], axis=1)
        unit = math.gcd(int(round(sx * 1000)), int(round(sz * 1000))) / 1000.0
        self.unit = unit
        self.cost = np.array([round(sx / unit)] * 4 + [round(sz / unit)] * 2, dtype=np.int64)

    def index(self, p: np.ndarray) -> int:
        """The node at position `p` (must lie on the lattice)."""
        i = int(round((p[0] - self.xs[0]) / self.info.step_x))
        j = int(round((p[1] - self.ys[0]) / self.info.step_x))
        k = int(round((p[2] - self.zs[0]) / self.info.step_z))
        if not (0 <= i < self.shape[0] and 0 <= j < self.shape[1] and 0 <= k < self.shape[2]):
            raise ValueError(f"position {p} is not on the lattice")
        q = self.positions[np.ravel_multi_index((i, j, k), self.shape)]
        if np.max(np.abs(q - p)) > 1e-6:
            raise ValueError(f"position {p} is not on the lattice")
        return int(np.ravel_multi_index((i, j, k), self.shape))

    def neighbours(self, nodes: np.ndarray, d: int) -> tuple[np.ndarray, np.ndarray]:
        """Neighbour node indices along move `d` and a mask of those inside the lattice."""
        ijk = self.ijk[nodes] + DIRS[d]
        ok = np.all((ijk >= 0) & (ijk < np.array(self.shape)), axis=1)
        out = np.zeros(len(nodes), np.int64)
        if ok.any():
            out[ok] = np.ravel_multi_index(tuple(ijk[ok].T), self.shape)
        return out, ok


@dataclass
class PathResult:
    length: float  # metres
    nodes: list[int]  # start ... goal
    goal_yaw: float  # ENU yaw at the goal from which the target is visible
    actions: int  # moves + turns + the final Stop, following the path from the start yaw


def path_actions(lat: Lattice, nodes: list[int], start_yaw: float, goal_yaw: float) -> list[Action]:
    """The actions that fly `nodes` from `start_yaw`, turn to `goal_yaw` and Stop.

    A move along the heading or 90 degrees off it needs no turn; a backward move is a left
    turn and then a move to the left. At the goal, the shorter way round to the goal yaw.
    """
    h = int(round(start_yaw / 90.0)) % 4
    out: list[Action] = []
    for a, b in zip(nodes, nodes[1:]):
        d = int(np.flatnonzero(np.all(DIRS == lat.ijk[b] - lat.ijk[a], axis=1))[0])
        if HEADING[d] is None:
            out.append(Action.GO_UP if DIRS[d][2] > 0 else Action.GO_DOWN)
            continue
        rel = (HEADING[d] - h) % 4
        if rel == 2:
            out.append(Action.TURN_LEFT)
            h = (h + 1) % 4
            rel = 1
        out.append({0: Action.GO_FORWARD, 1: Action.GO_LEFT, 3: Action.GO_RIGHT}[rel])
    g = int(round(goal_yaw / 90.0)) % 4
    left = (g - h) % 4
    out += [Action.TURN_LEFT] * left if left <= 2 else [Action.TURN_RIGHT] * (4 - left)
    return out + [Action.STOP]


def count_actions(lat: Lattice, nodes: list[int], start_yaw: float, goal_yaw: float) -> int:
    """Steps an episode needs to follow the path, Stop included (compared with the step limit)."""
    return len(path_actions(lat, nodes, start_yaw, goal_yaw))


def shortest_path(lat: Lattice, start: int, blocked: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
                  goal: Callable[[np.ndarray], Optional[tuple[int, float]]], max_length: float) -> Optional[PathResult]:
    """Shortest path from `start` to the first node accepted by `goal`, or None.

    `blocked(S, T, K)` says which moves from node S[i] to node T[i] (direction K[i]) are
    refused; `goal(nodes)` gets each bucket's newly settled nodes (in index order) and returns
    (node, yaw) for an accepted one.
    Buckets are settled in order of distance, so the first accepted node is a nearest one.
    """
    inf = np.iinfo(np.int64).max
    dist = np.full(lat.n, inf, np.int64)
    parent = np.full(lat.n, -1, np.int64)
    dist[start] = 0
    buckets: dict[int, list[np.ndarray]] = {0: [np.array([start])]}
    max_units = int(max_length / lat.unit + 1e-9)
    d = 0
    while buckets and d <= max_units:
        pending = buckets.pop(d, None)
        if pending is None:
            d += 1
            continue
        nodes = np.unique(np.concatenate(pending))
        nodes = nodes[dist[nodes] == d]
        if len(nodes) == 0:
            d += 1
            continue
        hit = goal(nodes)
        if hit is not None:
            node, yaw = hit
            path = [int(node)]
            while parent[path[-1]] >= 0:
                path.append(int(parent[path[-1]]))
            path.reverse()
            return PathResult(d * lat.unit, path, yaw, 0)
        src, dst, cost, dirs = [], [], [], []
        for k in range(6):
            nb, ok = lat.neighbours(nodes, k)
            c = d + lat.cost[k]
            better = ok.copy()
            better[ok] = c < dist[nb[ok]]
            src.append(nodes[better])
            dst.append(nb[better])
            cost.append(np.full(int(better.sum()), c, np.int64))
            dirs.append(np.full(int(better.sum()), k, np.int64))
        S, T, C, K = np.concatenate(src), np.concatenate(dst), np.concatenate(cost), np.concatenate(dirs)
        if len(S):
            free = ~np.asarray(blocked(S, T, K), bool)
            S, T, C = S[free], T[free], C[free]
            # several sources can reach one node: keep the cheapest, then the lowest source index
            order = np.lexsort((S, C, T))
            S, T, C = S[order], T[order], C[order]
            first = np.ones(len(T), bool)
            first[1:] = T[1:] != T[:-1]
            S, T, C = S[first], T[first], C[first]
            upd = C < dist[T]
            S, T, C = S[upd], T[upd], C[upd]
            dist[T] = C
            parent[T] = S
            for c in np.unique(C):
                buckets.setdefault(int(c), []).append(T[C == c])
        d += 1
    return None
