"""PRPSearcher planning: per-face uncertainty map, exploration advice (eq. 12-13), exploitation
advice from the cognitive map (DBSCAN), and the IPT planning query (eq. 15)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from avos_core.config import POSITIVE, check_ranges, one_of
from avos_core.errors import AvosError
from avos_nav.geometry import from_level_frame, level_frame, segment_blocked
from avos_core.interfaces import Memory, Planner
from avos_nav.maps import VoxelGrid, render_depth, visible_in_depth, visible_in_observation
from avos_nav.motion import INVERSE, action_toward, in_bounds_moves, pose_key, predict
from avos_plugins.prpsearcher.queries import FALLBACKS, Advice, PlanAnswer, PlanningQuery
from avos_plugins.prpsearcher.uncertainty import ATTENUATIONS, UncertaintyMap
from avos_core.types import Action, Decision, Observation, Pose, TaskView

from avos_plugins.prpsearcher import dumps

from avos_plugins.prpsearcher.common import TIMINGS, timed


@dataclass
class PlannerConfig:
    """Options of the PRPSearcher planner."""

    theta: float = 0.1  # IPT threshold on Reward(a*) / the normaliser (`ipt_normaliser`)
    ipt_normaliser: str = one_of("view", ("view", "total"))  # view: the most the cells within view range could give (3 faces each); total: the whole map's initial uncertainty (paper)
    use_exploration: bool = True  # False: never give exploration advice (w/o exploration ablation)
    use_exploitation: bool = True  # False: never give exploitation advice (w/o exploitation ablation)
    exploit_threshold: float = 0.5  # exploitation advice only when max(C) exceeds this
    dbscan_eps: float = 1.0  # DBSCAN radius in cells
    dbscan_min_samples: int = 3  # DBSCAN core size
    max_cluster_cells: int = 3000  # above this many cells at max(C), DBSCAN runs on 2x, 4x, ... coarser voxels
    attenuation: str = one_of("code", ATTENUATIONS)  # code: U *= 1 - exp(-alpha d / step_x) (released code); paper: U *= exp(-paper_alpha d)
    alpha: float = 0.15  # attenuation coefficient of the code formula (per step_x)
    paper_alpha: float = 0.015  # attenuation coefficient of the paper formula (per metre)
    uncertainty_cell_xy: Optional[float] = None  # uncertainty cell, metres; None: the scene's x_interval
    uncertainty_cell_z: Optional[float] = None  # uncertainty cell height; None: the scene's z_interval
    view_range: Optional[float] = None  # metres a view reaches; None: the observation's depth clip
    predict_width: int = 48  # width of the predicted depth images for candidate moves
    reward_stride: int = 2  # candidate rewards sum over every n-th cell column in x and y, scaled by n^2 (1: all cells)
    clearance: float = 2.0  # metres kept from known obstacles when checking a move
    tight_clearance: Optional[float] = 0.5  # when `clearance` leaves only the turns: metres kept from the measured points alone (None: only turn)
    fallback: str = one_of("exploitation", FALLBACKS)  # answer after failed re-asks: exploitation = the advice (then Go Forward), exploration, forward, stop
    goal_patience: int = 8  # steps one exploitation goal may be chased without getting nearer before its cells are dropped (also after 2 back-and-forth advices)
    revisit_window: int = 16  # exploitation never advises a move back to a pose of this many last steps (0: off)
    loop_visits: int = 2  # an answer moving to a pose flown to this many times in the last revisit_window steps is replaced by the most exploring other move (0: off)
    dump_views: bool = True  # with runner.dump_visuals: one PNG per step with the advice drawn
    initial_scan: bool = True  # turn to look all four ways in the first three steps (unless the target is sighted): a person's first move
    pursue: bool = True  # keep flying toward a candidate the answer approached until it is confirmed or ruled out
    pursuit_patience: int = 12  # steps a sighted candidate is pursued without being seen again
    max_depression: float = 30.0  # degrees below the horizon past which a sighted or pursued place is descended to (the view's half height is ~37)
    reach_radius: float = 12.0  # metres: this near the sighted place the pursuit ends (the view decides from there)
    keep_in_view: bool = True  # approach and pursuit prefer moves that keep the place in view (flying over or past it loses it)
    pursuit_misses: int = 2  # views in a row that show the pursued place and sight nothing there rule it out (0: never)
    miss_margin: float = 3.0  # metres the pursued place may lie behind the depth measured at its pixel and still count as in view

    def validate(self) -> None:
        check_ranges(self, {
            "theta": (0, None, ">= 0"), "exploit_threshold": (0, None, ">= 0"), "dbscan_eps": (POSITIVE, None, "> 0 cells"),
            "dbscan_min_samples": (1, None, ">= 1"), "max_cluster_cells": (1, None, ">= 1"), "alpha": (POSITIVE, None, "> 0"),
            "paper_alpha": (POSITIVE, None, "> 0"), "uncertainty_cell_xy": (POSITIVE, None, "> 0 metres, or null (the scene's)"),
            "uncertainty_cell_z": (POSITIVE, None, "> 0 metres, or null (the scene's)"),
            "view_range": (POSITIVE, None, "> 0 metres, or null (the depth clip)"), "predict_width": (8, None, ">= 8 pixels"),
            "reward_stride": (1, None, ">= 1"), "clearance": (0, None, ">= 0 metres"),
            "tight_clearance": (0, None, ">= 0 metres, or null (only turn)"), "goal_patience": (0, None, ">= 0 steps"),
            "revisit_window": (0, None, ">= 0 steps (0: off)"), "loop_visits": (0, None, ">= 0 (0: off)"),
            "pursuit_patience": (0, None, ">= 0 steps"), "max_depression": (0, 90, "0..90 degrees"),
            "reach_radius": (0, None, ">= 0 metres"), "pursuit_misses": (0, None, ">= 0 (0: never)"),
            "miss_margin": (0, None, ">= 0 metres")})


def row_keys(rows: np.ndarray) -> np.ndarray:
    """One int64 per row of non-negative integers (voxel indices), ordered as the rows are
    lexicographically: np.unique of the keys is np.unique(rows, axis=0) at a fraction of its cost."""
    span = rows.max(axis=0).astype(np.int64) + 1
    key = rows[:, 0].astype(np.int64)
    for j in range(1, rows.shape[1]):
        key = key * span[j] + rows[:, j]
    return key


def dbscan_lattice(coords: np.ndarray, weight: np.ndarray, eps: float, min_samples: float) -> Optional[np.ndarray]:
    """The labels of sklearn's ``DBSCAN(eps, min_samples).fit(coords, sample_weight=weight)`` for
    distinct points on the integer lattice (voxel indices), or None when they are not.

    The same clustering, numbered the same way, without the neighbour-tree machinery (a few ms
    per call): neighbours are the lattice offsets within `eps` (found by key lookup), core
    points have neighbour weight >= `min_samples`, clusters are the connected components of
    core points numbered in the order of their lowest-index core point (the order sklearn's
    scan starts them), and a border point joins the lowest-numbered cluster among its core
    neighbours (the first to reach it). Equal to sklearn's labels on randomised lattices
    (eps 1 to 2, weighted and not); None (use sklearn) for large `eps`, where the offsets multiply.
    """
    X = np.asarray(coords)
    n = len(X)
    if n == 0 or X.ndim != 2 or not np.array_equal(X, np.round(X)):
        return None
    r = int(np.floor(eps)) + 1
    rng_ = np.arange(-r, r + 1)
    off = np.stack(np.meshgrid(*([rng_] * X.shape[1]), indexing="ij"), -1).reshape(-1, X.shape[1])
    k = np.sum(off * off, axis=1)
    a, b = np.sqrt(k.astype(np.float64)) <= eps, k <= eps * eps
    if not np.array_equal(a, b):
        return None
    off = off[a & (k > 0)]
    if len(off) > 64:
        return None
    Xi = X.astype(np.int64)
    lo = Xi.min(axis=0) - r
    span = Xi.max(axis=0) + r - lo + 1
    strides = np.cumprod(np.concatenate(([1], span[::-1][:-1])))[::-1]
    keys = (Xi - lo) @ strides
    order = np.argsort(keys, kind="stable")
    sk = keys[order]
    if np.any(sk[1:] == sk[:-1]):
        return None  # duplicate points
    nb = np.full((n, len(off)), -1, np.int64)
    for j, o in enumerate(off):  # a handful of lattice offsets, each vectorised over all points
        q = keys + int(o @ strides)
        pos = np.minimum(np.searchsorted(sk, q), n - 1)
        hit = sk[pos] == q
        nb[hit, j] = order[pos[hit]]
    w = np.asarray(weight, np.float64)
    has = nb >= 0
    n_nb = w + np.where(has, w[np.maximum(nb, 0)], 0.0).sum(axis=1)
    core = n_nb >= min_samples
    labels = np.full(n, -1, np.intp)
    if not core.any():
        return labels
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    ii = np.repeat(np.arange(n), len(off))[has.reshape(-1)]
    jj = nb[has]
    e = core[ii] & core[jj]
    g = coo_matrix((np.ones(int(e.sum()), np.int8), (ii[e], jj[e])), shape=(n, n))
    _, comp = connected_components(g, directed=False)
    cidx = np.flatnonzero(core)
    first = np.full(comp.max() + 1, n, np.int64)
    np.minimum.at(first, comp[cidx], cidx)
    # clusters are numbered in the order of their lowest-index core point (sklearn's scan order)
    used = np.flatnonzero(first < n)
    num = np.full(comp.max() + 1, -1, np.int64)
    num[used[np.argsort(first[used], kind="stable")]] = np.arange(len(used))
    labels[cidx] = num[comp[cidx]]
    # a border point joins the lowest-numbered cluster among its core neighbours (the first to reach it)
    border = np.flatnonzero(~core)
    if len(border):
        nbb = nb[border]
        lab_nb = np.where((nbb >= 0) & core[np.maximum(nbb, 0)], labels[np.maximum(nbb, 0)], np.iinfo(np.int64).max)
        m = lab_nb.min(axis=1)
        ok = m != np.iinfo(np.int64).max
        labels[border[ok]] = m[ok]
    return labels


class PRPPlanner(Planner):
    """E-E balanced planning with the IPT prompt."""

    name = "prpsearcher"
    Config = PlannerConfig
    publishes = {
        "uncertainty": "UncertaintyMap (per-face, occlusion-aware)",
        "blocked": "(pose key, action) pairs the simulator refused",
        "last": "(pose, action) of the previous step",
        "goal": "the exploitation goal cell kept across steps, or None",
        "goal_steps": "steps the current goal has been kept",
        "goal_flips": "advices for the current goal that undid the previous move",
        "goal_stall": "steps the current goal was chased without getting nearer",
        "goal_nearest": "the nearest the UAV came to the current goal, metres",
        "advice_log": "per step: the advice given and the answer's source",
        "last_reward_fraction": "Reward(a*) / the IPT normaliser at the last check",
        "sighted": "world position of the candidate being pursued, or None",
        "sighted_steps": "steps since the pursued candidate was last approached",
        "recalled": "(world point, score) of the last place approached: the pursued one, kept when the pursuit reaches it, dropped when ruled out",
        "sighted_misses": "views in a row that showed the pursued place and sighted nothing",
        **TIMINGS,
    }

    def __init__(self, cfg: PlannerConfig, llm=None, segmenter=None):
        super().__init__(cfg, llm, segmenter)
        if llm is None:  # what the stage is given is known when it is built: refused at start, never in an episode
            raise AvosError("agent 'prpsearcher' needs an llm (set llm=offline or a chat model)")

    def reset(self, task: TaskView, memory: Memory) -> None:
        self.task, s = task, task.scene
        grid = VoxelGrid.from_scene(s, self.cfg.uncertainty_cell_xy or s.x_interval,
                                    self.cfg.uncertainty_cell_z or s.z_interval)
        alpha = self.cfg.alpha if self.cfg.attenuation == "code" else self.cfg.paper_alpha
        memory.uncertainty = UncertaintyMap(grid, self.cfg.attenuation, alpha, s.step_x)
        memory.blocked = set()
        memory.last = None
        memory.goal, memory.goal_steps, memory.goal_flips = None, 0, 0
        memory.goal_stall, memory.goal_nearest = 0, float("inf")
        memory.advice_log = []
        memory.sighted, memory.sighted_steps, memory.sighted_misses, memory.recalled = None, 0, 0, None
        memory.counters["N_theta"] += 0

    # -- uncertainty ------------------------------------------------------------------------
    def _range(self, obs: Observation) -> float:
        return float(self.cfg.view_range or obs.max_depth)

    def _observe_uncertainty(self, obs: Observation, memory: Memory) -> None:
        U = memory.uncertainty
        flat, c = U.grid.cells_within_centers(obs.pose.position, self._range(obs))
        vis = visible_in_observation(c, obs, 0.5 * float(np.linalg.norm(U.grid.cell)))
        U.observe(flat[vis], obs.pose.position)

    def _reward(self, pose: Pose, obs: Observation, memory: Memory, flat: np.ndarray, centres: np.ndarray,
                occ: np.ndarray, intr, near_cache: Optional[dict] = None) -> float:
        """Eq. 12 for a predicted pose: faces its predicted view would see, occluded only by known-occupied voxels.

        `near_cache` (one dict per step) keeps the cells within range of each predicted position:
        the two turns share the UAV's own position.
        """
        U = memory.uncertainty
        rng = self._range(obs)
        key = pose.position.tobytes()
        if near_cache is not None and key in near_cache:
            flat, c = near_cache[key]
        else:
            if near_cache is not None:  # the centres by column, once per step
                cols = near_cache.get("columns")
                if cols is None:
                    cols = near_cache["columns"] = np.ascontiguousarray(centres.T)
                p = pose.position
                # the same sum as np.sum(..., axis=1), term by term in the same order
                d2 = ((cols[0] - p[0]) ** 2 + (cols[1] - p[1]) ** 2) + (cols[2] - p[2]) ** 2
                near = np.flatnonzero(d2 <= rng * rng)
            else:
                near = np.sum((centres - pose.position) ** 2, axis=1) <= rng * rng
            flat, c = flat[near], centres.take(near, axis=0) if near.dtype != bool else np.compress(near, centres, axis=0)
            if near_cache is not None:
                near_cache[key] = (flat, c)
        # camera-frame coordinates once: project() and visible_in_depth() would each compute them
        # (row by row the same numbers, so the subset taken below equals recomputing it)
        cam = (c - pose.position) @ pose.rotation()
        z = cam[:, 2]
        fi = obs.intrinsics
        with np.errstate(divide="ignore", invalid="ignore"):
            u = fi.fx * cam[:, 0] / z + fi.cx
            v = fi.fy * cam[:, 1] / z + fi.cy
        inview = (z > 0.1) & (u >= 0) & (u < fi.width) & (v >= 0) & (v < fi.height)
        # np.compress: the rows of x[mask], several times faster for (N, 3) arrays
        flat, c, cam = flat[inview], np.compress(inview, c, axis=0), np.compress(inview, cam, axis=0)
        if len(flat) == 0:
            return 0.0
        depth = render_depth(occ, float(memory.occupancy.grid.cell.max()), pose, intr, rng, max_splat=3)
        vis = visible_in_depth(c, depth, intr, pose, rng, 0.5 * float(np.linalg.norm(U.grid.cell)), cam=cam)
        return U.reduction(flat[vis], pose.position, np.compress(vis, c, axis=0))

    # -- feasibility ------------------------------------------------------------------------
    def _feasible(self, obs: Observation, memory: Memory) -> list[Action]:
        pose, s = obs.pose, self.task.scene
        last = memory.last
        if last is not None and last[1] not in (Action.TURN_LEFT, Action.TURN_RIGHT) \
                and pose_key(last[0]) == pose_key(pose):
            memory.blocked.add((pose_key(pose), last[1]))  # the simulator refused that move from here
        pts = getattr(memory, "points", np.zeros((0, 3)))
        pts = pts[:: max(1, len(pts) // 4000)] if len(pts) else pts
        out, tight = [], []
        for a in in_bounds_moves(pose, s):
            if (pose_key(pose), a) in memory.blocked:
                continue
            if a not in (Action.TURN_LEFT, Action.TURN_RIGHT):
                end = predict(pose, a, s).position
                if memory.occupancy.segment_blocked(pose.position, end, self.cfg.clearance) or \
                        segment_blocked(pts, pose.position, end, self.cfg.clearance):
                    tight.append((a, end))
                    continue
            out.append(a)
        if self.cfg.tight_clearance is not None and set(out) <= {Action.TURN_LEFT, Action.TURN_RIGHT}:
            # hemmed in: a UAV at the corner of occupied 2 m cells passes nearer one of their centres
            # on every move than it is now, and would only turn for the rest of the episode; the
            # measured points (not cell centres) judge the moves then, with the tighter clearance
            # (the simulator refuses a collision once, and that move is not tried again from here)
            out += [a for a, end in tight if not segment_blocked(pts, pose.position, end, self.cfg.tight_clearance)]
        return out or [Action.TURN_LEFT, Action.TURN_RIGHT]

    # -- advice -----------------------------------------------------------------------------
    def _exploration(self, obs: Observation, memory: Memory, feasible: list[Action]) -> Optional[Advice]:
        best, frac = self._most_exploring(obs, memory, feasible)
        memory.last_reward_fraction = frac
        if best is None or frac <= self.cfg.theta:
            return None
        return Advice(best, float(frac))

    def _most_exploring(self, obs: Observation, memory: Memory, moves: list[Action]) -> tuple[Optional[Action], float]:
        """The move of `moves` whose predicted view clears the most uncertainty (eq. 12), and that
        reduction as a fraction of the IPT normaliser."""
        s, U = self.task.scene, memory.uncertainty
        intr = obs.intrinsics.scaled(self.cfg.predict_width,
                                     max(1, round(self.cfg.predict_width * obs.intrinsics.height / obs.intrinsics.width)))
        # one sphere of cells (and of occluders) around the UAV serves every candidate pose
        reach = self._range(obs) + max(s.step_x, s.step_z)
        k = self.cfg.reward_stride
        # k > 1: every k-th column of cells in x and y (all heights): the argmax needs a sample, not the sum
        flat, centres = U.grid.cells_within_centers(obs.pose.position, reach, max(1, k))
        n_reach = len(flat)
        g = U.values.take(flat, axis=0)  # max over the six faces column by column: the same maximum, ~10x faster
        keep = np.maximum(np.maximum(np.maximum(g[:, 0], g[:, 1]), np.maximum(g[:, 2], g[:, 3])),
                          np.maximum(g[:, 4], g[:, 5])) > 1e-3
        flat, centres = flat[keep], np.compress(keep, centres, axis=0)
        occ = memory.occupancy.occupied_centers()
        if len(occ):
            p = obs.pose.position  # np.sum(... ** 2, axis=1) term by term, in its order: the same sums, faster
            d2 = ((occ[:, 0] - p[0]) ** 2 + (occ[:, 1] - p[1]) ** 2) + (occ[:, 2] - p[2]) ** 2
            occ = np.compress(d2 <= reach * reach, occ, axis=0)
        best, best_r = None, -1.0
        near_cache: dict = {}
        for a in moves:
            r = self._reward(predict(obs.pose, a, s), obs, memory, flat, centres, occ, intr, near_cache)
            if r > best_r:
                best, best_r = a, r
        if self.cfg.ipt_normaliser == "view":
            # a camera sees at most three faces of a cell (one per axis): 3 per cell in reach is
            # the most one view could clear, whatever the size of the scene's map
            denom = 3.0 * n_reach * k * k
        else:
            denom = U.initial_total
        return best, (best_r * k * k / denom if denom > 0 else 0.0)

    def _exploitation(self, obs: Observation, memory: Memory, feasible: list[Action]) -> Optional[Advice]:
        cog = memory.cognitive
        cells, top = cog.max_cells()
        if top <= self.cfg.exploit_threshold or len(cells) == 0:
            memory.goal, memory.goal_steps = None, 0
            return None
        idx = cog.grid.unflat(cells)
        # many cells at the maximum (a whole building): cluster coarser voxels, weighted by
        # how many fine cells they hold, so DBSCAN stays fast; eps stays "one (coarse) cell"
        f = 1
        while len(idx) > self.cfg.max_cluster_cells and len(np.unique(row_keys(idx // f))) > self.cfg.max_cluster_cells:
            f *= 2
        if f == 1:  # distinct cells: np.unique's lexicographic row order is the flat-id order
            order = np.argsort(cells, kind="stable")
            coarse = idx[order]
            inverse = np.empty(len(cells), np.intp)
            inverse[order] = np.arange(len(cells))
            weight = np.ones(len(cells), np.int64)
        else:
            coarse = idx // f
            _, first, inverse, weight = np.unique(row_keys(coarse), return_index=True, return_inverse=True,
                                                  return_counts=True)
            coarse = coarse[first]
        inverse = inverse.reshape(-1)
        if int(weight.sum()) >= self.cfg.dbscan_min_samples:
            labels = dbscan_lattice(coarse, weight, self.cfg.dbscan_eps, self.cfg.dbscan_min_samples)
            if labels is None:
                from sklearn.cluster import DBSCAN  # here, not at import: sklearn costs ~2 s to import per process

                labels = DBSCAN(eps=self.cfg.dbscan_eps, min_samples=self.cfg.dbscan_min_samples).fit(
                    coarse.astype(np.float64), sample_weight=weight).labels_
        else:
            labels = np.full(len(coarse), -1)
        if np.any(labels >= 0):
            big = np.bincount(labels[labels >= 0], weights=weight[labels >= 0]).argmax()
            members = labels[inverse] == big
        else:
            members = np.ones(len(idx), bool)
        goal = cog.grid.center(cells[members]).mean(axis=0)
        dist = float(np.linalg.norm(goal - obs.pose.position))
        if memory.goal is not None and np.linalg.norm(goal - memory.goal) < self.task.scene.step_x:
            memory.goal_steps += 1
            # patience counts the steps that got no nearer: a goal across the scene takes more
            # than `goal_patience` steps to reach, and was dropped on the way
            memory.goal_stall = 0 if dist < memory.goal_nearest - 1.0 else memory.goal_stall + 1
            memory.goal_nearest = min(memory.goal_nearest, dist)
        else:
            memory.goal_steps, memory.goal_stall, memory.goal_nearest = 0, 0, dist
        memory.goal = goal
        last = memory.last[1] if memory.last is not None else None
        advice = action_toward(obs.pose, goal, self.task.scene, self._onward(obs, memory, feasible))
        if memory.goal_steps > 0 and last is not None and INVERSE.get(advice) is last:
            memory.goal_flips += 1  # the advice undoes the last move: the goal cannot be approached from here
        if memory.goal_steps == 0:
            memory.goal_flips = 0
        if memory.goal_stall > self.cfg.goal_patience or memory.goal_flips >= 2:
            cog.recognise(cells[members])  # unreachable or never seen up close: give it up
            memory.counters["goals_abandoned"] += 1
            memory.goal, memory.goal_steps, memory.goal_flips = None, 0, 0
            return self._exploitation(obs, memory, feasible)
        return Advice(advice, float(top))

    # -- pursuit of a sighted candidate ---------------------------------------------------------
    def _pursuit(self, obs: Observation, memory: Memory, feasible: list[Action]) -> Optional[Advice]:
        """The move toward the place sighted earlier, until the UAV is within `reach_radius` of it
        (what is there is then judged from the view) or after `pursuit_patience` steps."""
        goal = memory.sighted
        if goal is None:
            return None
        memory.sighted_steps += 1
        if float(np.linalg.norm(goal - obs.pose.position)) <= self.cfg.reach_radius:
            memory.sighted = None
            memory.counters["pursuits_reached"] += 1
            return None
        if memory.sighted_steps > self.cfg.pursuit_patience:
            memory.sighted = None
            memory.counters["pursuits_given_up"] += 1
            return None
        return Advice(action_toward(obs.pose, goal, self.task.scene, self._onward(obs, memory, feasible),
                                    self.cfg.max_depression, self._fov(obs)), memory.recalled[1])

    def _fov(self, obs: Observation) -> Optional[tuple[float, float]]:
        """Half the view's horizontal and vertical angles, in degrees (None without `keep_in_view`)."""
        if not self.cfg.keep_in_view:
            return None
        i = obs.intrinsics
        return float(np.degrees(np.arctan2(0.5 * i.width, i.fx))), float(np.degrees(np.arctan2(0.5 * i.height, i.fy)))

    def _onward(self, obs: Observation, memory: Memory, feasible: list[Action]) -> list[Action]:
        """Feasible moves that neither undo the last one nor return to a pose of the last
        `revisit_window` steps (all of them when none is left): chasing a goal that no feasible
        move approaches otherwise alternates Turn Left / Turn Right or Go Up / Go Down."""
        last = memory.last[1] if memory.last is not None else None
        recent = {pose_key(p) for p in memory.trajectory[-self.cfg.revisit_window - 1:-1]}
        towards = [a for a in feasible if pose_key(predict(obs.pose, a, self.task.scene)) not in recent]
        return [a for a in towards if a is not INVERSE.get(last)] or feasible

    def _unloop(self, obs: Observation, memory: Memory, feasible: list[Action], answer: PlanAnswer) -> PlanAnswer:
        """`answer`, unless its move returns to a pose flown to `loop_visits` times in the last
        `revisit_window` steps: then the most exploring of the other moves (without exploration:
        Go Forward, else the first). Advice that each view renews (a look-alike on either side, an
        exploration reward that moving back restores) otherwise swings between two poses until the
        step limit; the guard on exploitation alone does not stop the other sources."""
        if self.cfg.loop_visits <= 0 or answer.action is Action.STOP:
            return answer
        s = self.task.scene
        recent = [pose_key(p) for p in memory.trajectory[-self.cfg.revisit_window - 1:]]

        def visits(a: Action) -> int:
            return recent.count(pose_key(predict(obs.pose, a, s)))

        if visits(answer.action) < self.cfg.loop_visits:
            return answer
        others = [a for a in feasible if a is not answer.action and visits(a) < self.cfg.loop_visits]
        if not others:
            return answer
        memory.counters["loops_broken"] += 1
        if self.cfg.use_exploration:
            move = self._most_exploring(obs, memory, others)[0] or others[0]
        else:
            move = Action.GO_FORWARD if Action.GO_FORWARD in others else others[0]
        return PlanAnswer(move, False, "unloop")

    # -- the step -------------------------------------------------------------------------------
    def plan(self, obs: Observation, memory: Memory) -> Decision:
        with timed(memory, "uncertainty_observe"):
            self._observe_uncertainty(obs, memory)
        feasible = self._feasible(obs, memory)
        explore = exploit = None
        if self.cfg.use_exploration:
            with timed(memory, "candidate_rewards"):
                explore = self._exploration(obs, memory, feasible)
        if self.cfg.use_exploitation:
            with timed(memory, "dbscan"):
                exploit = self._exploitation(obs, memory, feasible)
        if explore is not None:
            memory.counters["N_theta"] += 1
        if exploit is not None:
            memory.counters["exploitation_advice"] += 1
        candidates = list(getattr(memory, "candidates", []))
        pursuit = None
        if self.cfg.pursue:
            pursuit = self._pursuit(obs, memory, feasible)
        # the pursued place in plain view: this view judges it, and a pursuit answer means nothing there looked like the target
        judged = pursuit is not None and self.cfg.pursuit_misses > 0 and \
            bool(visible_in_observation(memory.sighted[None], obs, self.cfg.miss_margin)[0])
        q = PlanningQuery(self.task.target_text, obs.rgb, tuple(feasible), memory.target_image, self.task.category,
                          exploit, explore, candidates, self.cfg.fallback,
                          self.task.id, memory.step, self.task.scene.step_x, self.task.scene.step_z, pursuit,
                          self.cfg.max_depression, tuple(self._onward(obs, memory, feasible)), fov=self._fov(obs),
                          recalled=None if memory.recalled is None else
                          (tuple(float(v) for v in level_frame(memory.recalled[0] - obs.pose.position, obs.pose)),
                           memory.recalled[1]))
        answer = self.llm.ask(q, memory.counters)
        if self.cfg.initial_scan and memory.step < 3 and answer.source not in ("identified", "approach", "landmark") \
                and Action.TURN_LEFT in feasible:
            # the advice rests on what one view showed; three turns show the other three ways first
            answer = PlanAnswer(Action.TURN_LEFT, False, "scan")
        answer = self._unloop(obs, memory, feasible, answer)
        if self.cfg.pursue and answer.source in ("approach", "landmark") and 0 <= answer.candidate < len(candidates) \
                and candidates[answer.candidate].aim is not None:
            memory.sighted, memory.sighted_steps = from_level_frame(*candidates[answer.candidate].aim, obs.pose), 0
            memory.sighted_misses, memory.recalled = 0, (memory.sighted, answer.confidence)
        elif judged and answer.source == "pursuit":
            memory.sighted_misses += 1
            if memory.sighted_misses >= self.cfg.pursuit_misses:
                # seen again from nearer and no longer like the target: a look-alike from afar
                memory.sighted, memory.sighted_misses, memory.recalled = None, 0, None
                memory.counters["pursuits_ruled_out"] += 1
        memory.counters[f"chose_{answer.source}"] += 1
        memory.last = (obs.pose, answer.action)
        memory.advice_log.append((exploit, explore, answer))
        if memory.dump_dir is not None and self.cfg.dump_views:
            dumps.write_view(memory.dump_dir / f"view_{memory.step:02d}.png", obs, q, answer)
        return Decision(answer.action, answer.identified,
                        {"source": answer.source, "exploit": exploit.action.value if exploit else None,
                         "explore": explore.action.value if explore else None})

    def finish(self, memory: Memory) -> None:
        if memory.dump_dir is not None and hasattr(memory, "uncertainty"):
            dumps.write_maps(memory.dump_dir, memory)
