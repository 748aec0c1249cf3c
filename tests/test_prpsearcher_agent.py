"""PRPSearcher on the boxes world: the gt segmenter's noise model, the stages, IPT, ablations, dumps."""
import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

import avos_testkit
from avos_core import plugins
from avos_core.config import InvalidConfig
from avos_core.errors import AvosError
from avos_core.runner import Worker, run_episode
from avos_core.tasks import load_task_file
from avos_core.types import Action, Pose, Task
from avos_plugins.gt_segmenter import GtConfig, GtSegmenter

SCENE = avos_testkit.SceneInfo("b1", -50, 50, -50, 50, 1, 30, step_x=10, step_z=5)


@pytest.fixture(scope="module", autouse=True)
def testkit():
    plugins.load_plugins()
    if "testkit" not in {i.name for i in plugins.plugins()}:
        plugins.register_plugin(avos_testkit, "testkit")


def red_car_tasks(tmp_path: Path) -> Path:
    """Boxes tasks whose target image shows the red car (the testkit's default image is grey)."""
    path = avos_testkit.write_task_file(tmp_path / "tasks", 3)
    img = np.full((96, 128, 3), 90, np.uint8)
    img[30:66, 40:88] = (30, 30, 200)  # BGR red, as cv2 writes it
    cv2.imwrite(str(path.parent / "target.png"), img)
    tasks = json.loads(path.read_text())
    for t in tasks:
        t["initial_pos"] = [0, -10, 6, -20, 0, 90]
    path.write_text(json.dumps(tasks))
    return path


def worker(tasks: Path, monkeypatch, *overrides: str) -> Worker:
    from hydra import compose, initialize_config_dir

    from avos_core.cli import CONF_DIR

    monkeypatch.setenv("AVOS_TEST_TASKS", str(tasks))
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose(config_name="config", overrides=["simulator=boxes", "dataset=boxes_tasks", "agent=prpsearcher",
                                                       "simulator.width=320", "simulator.height=240", *overrides])
    return Worker.create(cfg, None)


def run(tasks: Path, monkeypatch, *overrides: str, n: int = 1, dump=None):
    w = worker(tasks, monkeypatch, *overrides)
    sim, agent = w.slots[0]
    out = [run_episode(t, sim, agent, w.rc, dump) for t in load_task_file(tasks).tasks[:n]]
    w.close()
    return out


FRAMES: dict[int, object] = {}  # id(observation) -> the boxes world's privileged frame of that view


def boxes_obs(pose: Pose, w: int = 320, h: int = 240):
    sim = avos_testkit.BoxesSim(avos_testkit.BoxesConfig(width=w, height=h))
    obs = sim.reset(Task("t", SCENE, "easy", "", "x", (12, 31, 1), pose))
    FRAMES[id(obs)] = sim.privileged_frame()
    return obs


def gt(seg: GtSegmenter, obs, prompts):
    """What the runner does before a step: hand the view's ground truth to the privileged segmenter."""
    seg.observe_privileged(FRAMES[id(obs)])
    return seg.segment(obs, prompts)


def test_gt_segmenter_keeps_prompted_classes_only():
    seg = GtSegmenter(GtConfig(miss_near=0, miss_far=0, confusion_far=0))
    obs = boxes_obs(Pose(0, 10, 6, 90, -20))
    det = gt(seg, obs, ["parked car"])
    assert det.labels == ["parked car"] and len(det) == 1
    assert np.array_equal(det.mask(0), FRAMES[id(obs)].instance == 3)
    x0, y0, x1, y1 = det.boxes[0]
    ys, xs = np.nonzero(det.mask(0))
    assert (x0, y0, x1, y1) == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
    assert gt(seg, obs, ["tree"]).labels == []
    assert len(gt(seg, obs, ["vehicle"])) == 1  # a category word names its classes
    assert "car" in seg.vocabulary() and "ground" not in seg.vocabulary()


def test_gt_noise_grows_with_distance_and_is_deterministic():
    seg = GtSegmenter(GtConfig(seed=3, min_pixels=1, near_distance=10, far_distance=60, miss_near=0.0, miss_far=0.9))
    near = [boxes_obs(Pose(12 + dx, 20, 5, 90, -20), 160, 120) for dx in np.linspace(-3, 3, 25)]
    far = [boxes_obs(Pose(12 + dx, -25, 12, 90, -10), 160, 120) for dx in np.linspace(-3, 3, 25)]
    hit_near = sum(len(gt(seg, o, ["car"])) for o in near)
    hit_far = sum(len(gt(seg, o, ["car"])) for o in far)
    assert hit_near >= 22 and hit_far <= 10
    assert [len(gt(seg, o, ["car"])) for o in far] == [len(gt(seg, o, ["car"])) for o in far]
    with pytest.raises(AvosError, match="miss_far"):
        GtSegmenter(GtConfig(miss_far=1.5))


def test_gt_confuses_look_alikes_far_away_only():
    def seg(conf):
        return GtSegmenter(GtConfig(min_pixels=1, miss_near=0, miss_far=0, confusion_near=0, confusion_far=conf,
                                    near_distance=5, far_distance=20, look_alikes=[["car", "building"]]))

    far = boxes_obs(Pose(12, -30, 8, 90, -10))  # the car is ~60 m away
    assert gt(seg(0.0), far, ["building"]).labels == ["building", "building"]
    # an unprompted look-alike far away comes back under the prompted label
    assert gt(seg(1.0), far, ["building"]).labels == ["building"] * 3
    near = boxes_obs(Pose(12, 22, 4, 90, -20))  # a few metres from the car
    assert "car" in gt(seg(1.0), near, ["car"]).labels


def test_prpsearcher_finds_the_red_car_and_stops(tmp_path, monkeypatch):
    (res,) = run(red_car_tasks(tmp_path), monkeypatch, dump=tmp_path / "dump")
    assert res.error is None
    assert res.stopped and res.success, res.trace
    assert res.counters["llm_calls_related_semantics"] == 1 and res.counters["llm_calls_attraction"] == 1
    d = tmp_path / "dump" / "episode_1"
    for name in ("cognitive_topdown.png", "uncertainty_topdown.png", "semantic_map.ply", "view_00.png"):
        assert (d / name).is_file(), name


def test_theta_controls_exploration_advice(tmp_path, monkeypatch):
    tasks = red_car_tasks(tmp_path)
    never = run(tasks, monkeypatch, "agent.planner.theta=1.0")[0]
    always = run(tasks, monkeypatch, "agent.planner.theta=0")[0]
    off = run(tasks, monkeypatch, "agent=prpsearcher_wo_exploration", "agent.planner.theta=0")[0]
    assert never.counters["N_theta"] == 0 and off.counters["N_theta"] == 0
    assert always.counters["N_theta"] == always.steps
    no_exploit = run(tasks, monkeypatch, "agent=prpsearcher_wo_exploitation")[0]
    assert no_exploit.counters.get("exploitation_advice", 0) == 0


def test_bad_planner_options_fail_on_one_line(tmp_path, monkeypatch):
    with pytest.raises(AvosError, match="attenuation"):
        worker(red_car_tasks(tmp_path), monkeypatch, "agent.planner.attenuation=sideways")
    with pytest.raises(AvosError, match="prompt_mode"):
        worker(red_car_tasks(tmp_path), monkeypatch, "agent.perceiver.prompt_mode=guess")
    # numbers out of range name their field and the valid range, on one line
    for override, valid in (("agent.planner.clearance=-1", ">= 0 metres"), ("agent.planner.dbscan_eps=0", "> 0 cells"),
                            ("agent.planner.max_depression=120", "0..90 degrees"), ("agent.planner.reward_stride=0", ">= 1"),
                            ("agent.perceiver.depth_stride=0", ">= 1 pixel"), ("agent.perceiver.max_classes=2", ">= min_classes"),
                            ("agent.reasoner.recognition_factor=-1", ">= 0"), ("llm.inspiration=2", "0..1"),
                            ("llm.confirm_distance=-3", ">= 0 metres")):
        with pytest.raises(InvalidConfig) as err:
            worker(red_car_tasks(tmp_path), monkeypatch, f"++{override}")
        msg = str(err.value)
        assert "\n" not in msg and override.split("=")[0] in msg and valid in msg, msg


def test_a_pursuit_the_view_no_longer_supports_is_ruled_out(tmp_path, monkeypatch):
    """The answer approached the red car at the first step, then (a stand-in for a reasoner that no
    longer sees the target there) only continues the pursuit: views that show the pursued place
    and sight nothing there end it after `pursuit_misses` of them; with 0 only reach or patience do."""
    from avos_plugins.prpsearcher.queries import PlanAnswer

    tasks = red_car_tasks(tmp_path)

    def flown(*overrides):
        w = worker(tasks, monkeypatch, "+agent.planner.initial_scan=false", "runner.step_limit=6", *overrides)
        sim, agent = w.slots[0]
        real = agent.planner.llm
        seen = []

        class Fickle:
            def ask(self, q, counters):
                if type(q).__name__ != "PlanningQuery":
                    return real.ask(q, counters)
                seen.append(q.pursuit is not None)
                cars = [i for i, c in enumerate(q.candidates) if c.offset is not None and "car" in c.label]
                if len(seen) == 1 and cars:
                    return PlanAnswer(Action.GO_FORWARD, False, "approach", cars[0])
                if q.pursuit is not None:
                    return PlanAnswer(q.pursuit.action, False, "pursuit")
                return PlanAnswer(Action.TURN_LEFT, False, "default")

        agent.planner.llm = Fickle()
        res = run_episode(load_task_file(tasks).tasks[0], sim, agent, w.rc)
        w.close()
        return res, seen

    res, seen = flown()
    assert seen[1] and res.counters["pursuits_ruled_out"] == 1, (seen, res.counters)
    assert seen[1:3] == [True, True] and not any(seen[3:]), seen  # two views in a row of the place, then no pursuit
    res, seen = flown("+agent.planner.pursuit_misses=0")
    assert res.counters.get("pursuits_ruled_out", 0) == 0 and seen[3], (seen, res.counters)


def test_a_far_goal_is_kept_while_the_uav_gets_nearer_and_dropped_once_it_stalls():
    """`goal_patience` counts the steps that got no nearer to the exploitation goal: a cluster
    across a large scene takes more steps than that to reach and is kept all the way, while a
    goal the UAV no longer gets nearer to is dropped after `goal_patience` more steps."""
    from types import SimpleNamespace

    from avos_nav.maps import VoxelGrid
    from avos_plugins.citysim.scenes import scene_info
    from avos_plugins.prpsearcher.planner import PlannerConfig, PRPPlanner

    scene = scene_info("3")
    grid = VoxelGrid.from_scene(scene, 5.0, 5.0)
    goal_cells = grid.flat_of_points(np.array([[150.0, 0.0, 6.0], [150.0, 5.0, 6.0], [150.0, 10.0, 6.0]]))
    recognised = set()

    class Cognitive:  # the cluster at max(C) until the planner gives it up
        def __init__(self):
            self.grid = grid

        def max_cells(self):
            left = np.array([c for c in goal_cells if c not in recognised], np.int64)
            return left, (1.0 if len(left) else 0.0)

        def recognise(self, flat):
            recognised.update(int(c) for c in flat)

    cfg = PlannerConfig(goal_patience=4)
    planner = PRPPlanner(cfg, llm=object())
    planner.task = SimpleNamespace(scene=scene)
    memory = SimpleNamespace(cognitive=Cognitive(), goal=None, goal_steps=0, goal_flips=0, goal_stall=0,
                             goal_nearest=float("inf"), last=None, trajectory=[], counters=Counter())
    feasible = [Action.GO_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT]
    for step in range(12):  # 20 m nearer each step, from 300 m away: 12 steps, three times the patience
        pose = Pose(-150.0 + 20.0 * step, 5.0, 6.0, 0.0)
        assert planner._exploitation(SimpleNamespace(pose=pose), memory, feasible) is not None, step
        memory.last, memory.trajectory = (pose, Action.GO_FORWARD), memory.trajectory + [pose]
    assert memory.counters["goals_abandoned"] == 0
    held = 0
    while memory.counters["goals_abandoned"] == 0 and held < 20:  # now it stays put
        planner._exploitation(SimpleNamespace(pose=pose), memory, feasible)
        held += 1
    assert memory.counters["goals_abandoned"] == 1 and held == cfg.goal_patience + 1, held


def test_an_answer_swinging_between_two_poses_is_replaced_on_the_third_return():
    """Whatever the answer's source, a move to a pose flown to `loop_visits` times in the last
    `revisit_window` steps is replaced by the most exploring of the other moves (exploration off:
    Go Forward); a move to a pose seen once, or `loop_visits=0`, keeps the answer."""
    from types import SimpleNamespace

    from avos_nav.motion import predict
    from avos_plugins.citysim.scenes import scene_info
    from avos_plugins.prpsearcher.planner import PlannerConfig, PRPPlanner
    from avos_plugins.prpsearcher.queries import PlanAnswer

    scene = scene_info("1")
    a = Pose(0.0, 30.0, 6.0, -90.0)
    b = predict(a, Action.GO_RIGHT, scene)
    assert predict(b, Action.GO_LEFT, scene).position.tolist() == a.position.tolist()
    feasible = [Action.GO_FORWARD, Action.GO_LEFT, Action.GO_RIGHT, Action.TURN_LEFT]

    def answer(cfg, trajectory, explored=None):
        planner = PRPPlanner(cfg, llm=object())
        planner.task = SimpleNamespace(scene=scene)
        offered = []
        if explored is not None:
            planner._most_exploring = lambda obs, memory, moves: (offered.extend(moves) or explored, 0.5)
        memory = SimpleNamespace(trajectory=trajectory, counters=Counter())
        out = planner._unloop(SimpleNamespace(pose=a), memory, feasible, PlanAnswer(Action.GO_RIGHT, False, "approach"))
        return out, memory.counters["loops_broken"], offered

    out, broken, _ = answer(PlannerConfig(use_exploration=False), [a, b, a])  # b flown to once
    assert (out.action, out.source, broken) == (Action.GO_RIGHT, "approach", 0)
    out, broken, _ = answer(PlannerConfig(use_exploration=False), [a, b, a, b, a])
    assert (out.action, out.source, broken) == (Action.GO_FORWARD, "unloop", 1)
    out, broken, offered = answer(PlannerConfig(), [a, b, a, b, a], explored=Action.TURN_LEFT)
    assert (out.action, out.source) == (Action.TURN_LEFT, "unloop") and Action.GO_RIGHT not in offered
    out, broken, _ = answer(PlannerConfig(use_exploration=False, loop_visits=0), [a, b, a, b, a])
    assert out.action is Action.GO_RIGHT and broken == 0
    out, broken, _ = answer(PlannerConfig(use_exploration=False, revisit_window=2), [b, a, b, a, a, a])
    assert out.action is Action.GO_RIGHT  # b's visits lie before the window


def test_a_uav_at_the_corner_of_occupied_cells_is_not_left_only_turning():
    """A UAV at the shared corner of occupied 2 m cells (1.7 m from their centres, 1.8 m from the
    measured surface) passes nearer one of those centres on every move than it is now, so the voxel
    test leaves only the turns (seen: 4 of 240 development episodes turned in place for 40 steps);
    the moves clear of the measured points by `tight_clearance` are then offered, the one through
    the points is not, and `tight_clearance=None` keeps the turns only."""
    from types import SimpleNamespace

    from avos_nav.maps import VoxelGrid
    from avos_nav.maps.occupancy import OCCUPIED, OccupancyMap
    from avos_plugins.citysim.scenes import scene_info
    from avos_plugins.prpsearcher.planner import PlannerConfig, PRPPlanner

    scene = scene_info("1")
    pose = Pose(20.0, 30.0, 6.0, 90.0)
    grid = VoxelGrid.from_bounds([-100.0, -100.0, 0.0], [100.0, 100.0, 40.0], 2.0)  # cell corners at even metres
    occ = OccupancyMap(grid)
    corner = np.array([[dx, dy, dz] for dx in (-1, 1) for dy in (-1, 1) for dz in (-1, 1) if (dx, dy) != (1, 1)], float)
    flat = np.unique(grid.flat_of_points(pose.position + corner))
    occ.state[flat], occ._occupied = OCCUPIED, flat
    # the measured surface: a post 1.8 m off, on the (-x, -y) diagonal, from the ground to 10 m
    post = np.array([[18.7, 28.7, z] for z in np.arange(0.0, 10.0, 0.25)])

    def feasible(cfg):  # reads `post` when called
        planner = PRPPlanner(cfg, llm=object())
        planner.task = SimpleNamespace(scene=scene)
        memory = SimpleNamespace(occupancy=occ, points=post, blocked=set(), last=None)
        return set(planner._feasible(SimpleNamespace(pose=pose), memory))

    turns = {Action.TURN_LEFT, Action.TURN_RIGHT}
    assert feasible(PlannerConfig(tight_clearance=None)) == turns
    assert feasible(PlannerConfig()) == turns | {Action.GO_UP, Action.GO_DOWN, Action.GO_LEFT, Action.GO_RIGHT,
                                                 Action.GO_FORWARD}
    # a lamp post 5 m ahead (heading +y) blocks Go Forward; Go Left passes the first post 1.3 m off
    post = np.vstack([post, [[20.0, 35.0, z] for z in np.arange(0.0, 10.0, 0.25)]])
    assert feasible(PlannerConfig()) == turns | {Action.GO_UP, Action.GO_DOWN, Action.GO_LEFT, Action.GO_RIGHT}
    assert Action.GO_LEFT not in feasible(PlannerConfig(tight_clearance=1.5))
    with pytest.raises(InvalidConfig, match="tight_clearance"):
        PlannerConfig(tight_clearance=-1.0).validate()
