"""The CityAVOS action model, shared by simulators (to move) and agents (to predict moves)."""
from __future__ import annotations

import numpy as np

from avos_core.types import Action, Pose, SceneInfo, normalize_yaw

TURN_DEG = 90.0
LOW_MARGIN = 1.0  # degrees: how far inside the view an object's near low corner counts as in view
# the move that takes another back (Go Forward has none: there is no Go Backward)
INVERSE = {Action.TURN_LEFT: Action.TURN_RIGHT, Action.TURN_RIGHT: Action.TURN_LEFT, Action.GO_LEFT: Action.GO_RIGHT,
           Action.GO_RIGHT: Action.GO_LEFT, Action.GO_UP: Action.GO_DOWN, Action.GO_DOWN: Action.GO_UP}


def pose_key(p: Pose) -> tuple:
    """A pose rounded so that the same lattice pose reached by different moves compares equal."""
    return (round(p.x, 1), round(p.y, 1), round(p.z, 1), round(p.yaw))


def apply_action(pose: Pose, action: Action, step_x: float, step_z: float) -> Pose:
    """The pose an action leads to, ignoring obstacles and bounds (Stop keeps the pose)."""
    if action is Action.GO_UP:
        return pose.moved(z=pose.z + step_z)
    if action is Action.GO_DOWN:
        return pose.moved(z=pose.z - step_z)
    if action is Action.TURN_LEFT:
        return pose.moved(yaw=normalize_yaw(pose.yaw + TURN_DEG))
    if action is Action.TURN_RIGHT:
        return pose.moved(yaw=normalize_yaw(pose.yaw - TURN_DEG))
    offset = {Action.GO_FORWARD: 0.0, Action.GO_LEFT: TURN_DEG, Action.GO_RIGHT: -TURN_DEG}.get(action)
    if offset is None:
        return pose
    h = np.radians(pose.yaw + offset)
    return pose.moved(x=pose.x + step_x * float(np.cos(h)), y=pose.y + step_x * float(np.sin(h)))


def predict(pose: Pose, action: Action, scene: SceneInfo) -> Pose:
    """`apply_action` with the scene's step sizes."""
    return apply_action(pose, action, scene.step_x, scene.step_z)


def in_bounds_moves(pose: Pose, scene: SceneInfo) -> list[Action]:
    """Move actions whose resulting pose stays inside the scene bounds."""
    return [a for a in Action.moves() if scene.contains(predict(pose, a, scene))]


def action_toward_offset(offset: tuple[float, float, float], feasible: list[Action], step_x: float,
                         step_z: float, max_depression: float | None = None,
                         fov: tuple[float, float] | None = None) -> Action:
    """`action_toward` for a goal given as (ahead, left, up) metres from the UAV (a candidate's offset)."""
    scene = SceneInfo("offset", -np.inf, np.inf, -np.inf, np.inf, -np.inf, np.inf, step_x=step_x, step_z=step_z)
    return action_toward(Pose(0.0, 0.0, 0.0), np.asarray(offset, float), scene, list(feasible), max_depression, fov)


def in_view(pose: Pose, goal: np.ndarray, fov: tuple[float, float], margin: float = 5.0) -> bool:
    """Whether `goal` lies inside the level camera's field of view at `pose`: (half horizontal,
    half vertical) angles in degrees, less `margin` so that an object's centre keeps some of it in view."""
    delta = np.asarray(goal, float) - pose.position
    horiz = float(np.hypot(delta[0], delta[1]))
    if horiz < 1e-6:
        return False
    bearing = normalize_yaw(np.degrees(np.arctan2(delta[1], delta[0])) - pose.yaw)
    elevation = np.degrees(np.arctan2(delta[2], horiz))
    return abs(bearing) <= fov[0] - margin and abs(elevation) <= fov[1] - margin


def loses_base(offset: tuple[float, float, float], low: tuple[float, float, float], feasible: list[Action],
               step_x: float, step_z: float, fov: tuple[float, float]) -> bool:
    """Whether every translation that gets nearer to `offset` (ahead, left, up metres from the UAV) drops
    `low`, the object's near low corner and in view now, out of the view: with 10 or 20 m moves a
    level camera overshoots from where it sees a small object whole to where it sees its top only."""
    here = Pose(0.0, 0.0, 0.0)
    goal, base = np.asarray(offset, float), np.asarray(low, float)
    if not in_view(here, base, fov, LOW_MARGIN):
        return False
    now = float(np.linalg.norm(goal))
    nearer = [p for p in (apply_action(here, a, step_x, step_z) for a in feasible
                          if a not in (Action.TURN_LEFT, Action.TURN_RIGHT, Action.STOP))
              if float(np.linalg.norm(goal - p.position)) < now - 1e-9]
    return bool(nearer) and not any(in_view(p, base, fov, LOW_MARGIN) for p in nearer)


def action_toward(pose: Pose, goal: np.ndarray, scene: SceneInfo, candidates: list[Action] | None = None,
                  max_depression: float | None = None, fov: tuple[float, float] | None = None) -> Action:
    """The move that best approaches `goal`: turn when it lies behind, climb or descend to its height.

    Among translations (forward, left, right, up, down) the one that most reduces the distance
    to the goal wins; when the goal is behind the UAV (more than 135 degrees off the heading) a
    turn toward it is preferred so that the camera can see where the UAV is going. With
    `max_depression` (degrees), a goal lying farther below the horizon than that is descended to
    first: the camera looks level, so flying on would drop it out of the bottom of the view.
    With `fov` (see `in_view`), a goal in view now is approached by the best move that keeps it
    in view when there is one: flying past an object near by (over it, beside it) loses it, and
    the view, not the memory of where it was, is what confirms it.
    """
    cands = candidates if candidates is not None else in_bounds_moves(pose, scene)
    if not cands:
        return Action.TURN_LEFT
    goal = np.asarray(goal, float)
    delta = goal - pose.position
    horiz = float(np.hypot(delta[0], delta[1]))
    if max_depression is not None and Action.GO_DOWN in cands and delta[2] < -0.5 * scene.step_z \
            and np.degrees(np.arctan2(-delta[2], max(horiz, 1e-6))) > max_depression:
        return Action.GO_DOWN
    turn = None
    if horiz > 1e-6:
        bearing = normalize_yaw(np.degrees(np.arctan2(delta[1], delta[0])) - pose.yaw)
        turn = Action.TURN_LEFT if bearing > 0 else Action.TURN_RIGHT
        if abs(bearing) > 135.0 and turn in cands:
            return turn
    now = float(np.linalg.norm(delta))
    moves = []  # (action, pose after it, its distance to the goal)
    for a in cands:
        if a not in (Action.TURN_LEFT, Action.TURN_RIGHT):
            after = predict(pose, a, scene)
            moves.append((a, after, float(np.linalg.norm(goal - after.position))))
    if fov is not None and in_view(pose, goal, fov):
        kept = [m for m in moves if in_view(m[1], goal, fov)]
        # only moves that also get nearer count as keeping it: else the plain nearest move
        if any(d < now - 1e-9 for _, _, d in kept):
            moves = kept
    best, best_d = None, now
    for a, _, d in moves:
        if d < best_d - 1e-9:
            best, best_d = a, d
    if best is not None:
        return best
    if turn is not None and turn in cands:
        return turn
    return cands[0]
