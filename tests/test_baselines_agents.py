"""The baseline agents in the boxes world: they fly, stop only through the identification query,
and their key mechanism changes what they do."""
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))

from avos_testkit import BoxesConfig, BoxesSim, write_task_file  # noqa: E402
from baseline_fakes import BoxesSegmenter, FakeKit, FakeLLM  # noqa: E402

from avos_core.config import RunnerConfig, build  # noqa: E402
from avos_core.interfaces import Agent  # noqa: E402
from avos_plugins.baselines.frontiers import Frontier  # noqa: E402
from avos_core.runner import run_episode  # noqa: E402
from avos_core.tasks import load_task_file  # noqa: E402
from avos_core.types import Action  # noqa: E402

import avos_plugins.baselines  # noqa: E402,F401

CONF = Path(__file__).resolve().parent.parent / "plugins" / "baselines" / "conf" / "agent"
AGENTS = ["fbe", "fbe_paper", "l3mvn", "wmnav", "stmr", "vlfm"]


@pytest.fixture(scope="module")
def tasks(tmp_path_factory):
    return load_task_file(write_task_file(tmp_path_factory.mktemp("boxes"), 3)).tasks


def make_agent(name, llm, **planner):
    cfg = OmegaConf.merge({"seed": 0}, {"agent": OmegaConf.load(CONF / f"{name}.yaml")})
    agent_cfg = OmegaConf.to_container(cfg, resolve=True)["agent"]
    agent_cfg["planner"].update(planner)
    seg = BoxesSegmenter(None)
    stages = [build(k, agent_cfg[k], k, llm=llm, segmenter=seg) for k in ("perceiver", "reasoner", "planner")]
    return Agent(name, *stages)


class NeverKit(FakeKit):
    def identify(self, *a, **k):
        return False, 0.0, -1


class AlwaysKit(FakeKit):
    def identify(self, target_image, view, text, category, candidates):
        return True, 1.0, -1


@pytest.mark.parametrize("name", AGENTS)
def test_agent_flies_and_stops_only_when_identified(name, tasks):
    sim = BoxesSim(BoxesConfig())
    never = FakeLLM(kit=NeverKit())
    r = run_episode(tasks[0], sim, make_agent(name, never), RunnerConfig(save_trace=True))
    assert not r.stopped and r.steps == tasks[0].scene.step_limit
    assert r.path_length > 0, f"{name} never moved"
    assert never.asked["target_identification"] >= 1
    always = FakeLLM(kit=AlwaysKit())
    r = run_episode(tasks[0], sim, make_agent(name, always), RunnerConfig())
    assert r.stopped and r.steps == 1 and r.trace[0]["identified"]


@pytest.mark.parametrize("name", AGENTS)
def test_agent_is_deterministic(name, tasks):
    def actions():
        r = run_episode(tasks[1], BoxesSim(BoxesConfig()), make_agent(name, FakeLLM()), RunnerConfig())
        return [s["action"] for s in r.trace]
    assert actions() == actions()


def test_fbe_goes_to_the_nearest_frontier_and_fbe_paper_sweeps(tasks):
    llm = FakeLLM(kit=NeverKit())
    agent = make_agent("fbe", llm)
    r = run_episode(tasks[0], BoxesSim(BoxesConfig()), agent, RunnerConfig())
    assert agent.memory.counters["replans"] >= 2
    paper = run_episode(tasks[0], BoxesSim(BoxesConfig()), make_agent("fbe_paper", llm, vertical_prob=0.0), RunnerConfig())
    acts = {s["action"] for s in paper.trace}
    assert acts <= {"Go Forward", "Turn Left"}, acts
    assert [s["action"] for s in r.trace] != [s["action"] for s in paper.trace]


def frontier(x):
    return Frontier(size=5, waypoint=np.array([x, 0.0, 10.0]), centroid=np.array([x, 0.0, 10.0]),
                    voxels=np.zeros((1, 3), int))


def test_l3mvn_rule_best_above_threshold_else_nearest_above_low_else_nearest(tasks):
    kit = FakeKit(related={"car": 0.9, "building": 0.2})
    agent = make_agent("l3mvn", FakeLLM(kit=kit))
    pl = agent.planner
    agent.reset(tasks[0].view())
    costs = np.array([10.0, 20.0, 30.0])
    fr = [frontier(10), frontier(20), frontier(30)]

    def pick(classes):
        pl.near_classes = lambda f, m: classes
        return pl.select(fr, costs, None, agent.memory)

    assert pick([[], ["building"], ["car"]]) == 2  # best score 0.9 >= 0.3
    assert pick([[], ["building"], ["building"]]) == 1  # nothing >= 0.3: nearest with >= 0.1
    assert pick([[], [], []]) == 0  # default scores only: nearest
    kit.related["car"] = 0.25
    assert pick([[], ["building"], ["car"]]) == 1  # 0.25 < 0.3: nearest above 0.1


def test_vlfm_prefers_the_frontier_with_higher_value(tasks):
    agent = make_agent("vlfm", FakeLLM())
    r = run_episode(tasks[0], BoxesSim(BoxesConfig()), agent, RunnerConfig())
    vm, m = agent.memory.value_map, agent.memory.map
    assert vm is not None and vm.confidence.max() > 0 and r.steps > 0
    pl = agent.planner
    a = Frontier(3, np.zeros(3), np.zeros(3), np.array([[0, 0, 0], [0, 0, 1], [0, 1, 0]]))
    b = Frontier(3, np.zeros(3), np.zeros(3), np.array([[5, 5, 0], [5, 5, 1], [5, 6, 0]]))
    for f, v in ((a, 0.1), (b, 0.8)):
        vm.value[np.ravel_multi_index(tuple(f.voxels.T), m.shape)] = v
    assert pl.select([a, b], np.array([1.0, 50.0]), None, agent.memory) == 1
    vm.value[:] = 0.5
    assert pl.select([a, b], np.array([1.0, 50.0]), None, agent.memory) == 0  # a tie goes to the nearest


def test_vlfm_confidence_weighting_changes_the_value_map(tasks):
    maps = []
    for use in (True, False):
        agent = make_agent("vlfm", FakeLLM(kit=NeverKit()))
        agent.reasoner.cfg.use_confidence = use
        run_episode(tasks[0], BoxesSim(BoxesConfig()), agent, RunnerConfig())
        maps.append(agent.memory.value_map.confidence.copy())
    assert not np.allclose(maps[0], maps[1])


def test_wmnav_lowers_curiosity_of_what_it_saw_and_turns_toward_unseen(tasks):
    agent = make_agent("wmnav", FakeLLM(kit=NeverKit()))
    r = run_episode(tasks[0], BoxesSim(BoxesConfig()), agent, RunnerConfig())
    cur = agent.memory.curiosity
    assert cur.value.min() < 10.0 and cur.value.max() == 10.0
    # the first view scores low, so the unseen directions (curiosity 10) win: a turn
    assert r.trace[0]["action"] in ("Turn Left", "Turn Right")


def test_stmr_matrix_puts_a_landmark_where_it_is(tasks):
    agent = make_agent("stmr", FakeLLM(kit=NeverKit()))
    sim = BoxesSim(BoxesConfig(width=128, height=96))
    task = tasks[0]  # starts at the origin facing +x (yaw 0), the building spans x 30..40
    obs = sim.reset(task)
    agent.reset(task.view())
    agent.observe_privileged(sim.privileged_frame())  # as the runner does before a step
    agent.perceiver.perceive(obs, agent.memory)
    grid, legend, marks, cell, _ = agent.planner.matrix(obs, agent.memory)
    n = len(grid)
    assert grid[n // 2][n // 2] == "U"
    assert "building" in legend.values()
    code = next(k for k, v in legend.items() if v == "building")
    rows = [r for r in range(n) if code in grid[r]]
    assert rows and max(rows) < n // 2, "the building ahead must appear in rows ahead of the UAV"
    d = next(m[1] for m in marks if m[0] == "building")
    assert next(m[3] for m in marks if m[0] == "building") == pytest.approx(20.0, abs=5.0)  # the box is 20 m tall
    assert 25.0 <= d <= 45.0
    assert next(m[2] for m in marks if m[0] == "building").startswith("ahead")
    bare = make_agent("stmr", FakeLLM(kit=NeverKit()), max_landmarks=0)  # the landmark ablation
    bare.reset(task.view())
    bare.observe_privileged(sim.privileged_frame())
    bare.perceiver.perceive(obs, bare.memory)
    assert bare.planner.matrix(obs, bare.memory)[2] == []


def test_stmr_gives_up_a_landmark_it_cannot_get_nearer_and_marks_its_trail(tasks):
    agent = make_agent("stmr", FakeLLM(kit=NeverKit()))
    task = tasks[0]
    agent.reset(task.view())
    p = agent.planner
    cell = 5.0
    for _ in range(p.cfg.patience - 1):
        p._track([("building", 23.0, "ahead")], [np.array([30.0, 0.0])], cell)
    assert p.given_up == []
    p._track([("building", 23.0, "ahead")], [np.array([30.0, 0.0])], cell)
    assert len(p.given_up) == 1 and np.allclose(p.given_up[0], [30.0, 0.0])
    # a landmark that comes nearer while listed is being reached, not given up
    for d in (60.0, 50.0, 40.0, 30.0, 25.0, 21.0, 20.5):
        p._track([("car", d, "ahead")], [np.array([100.0, 0.0])], cell)
    assert len(p.given_up) == 1
    sim = BoxesSim(BoxesConfig(width=128, height=96))
    obs = sim.reset(task)
    agent.observe_privileged(sim.privileged_frame())
    agent.perceiver.perceive(obs, agent.memory)
    grid, *_ = p.matrix(obs, agent.memory)
    n = len(grid)
    assert grid[n // 2][n // 2 + 1] == "*" and grid[0][0] == "."  # the UAV's surroundings are visited ground


def test_refused_move_is_not_repeated(tasks):
    class Wall(BoxesSim):
        def step(self, action):
            from avos_core.types import StepOutcome

            if action is Action.GO_FORWARD:
                return StepOutcome(self.observe(), False, "collision")
            return super().step(action)

    for name in ("fbe", "fbe_paper"):
        r = run_episode(tasks[0], Wall(BoxesConfig()), make_agent(name, FakeLLM(kit=NeverKit()), **(
            {"vertical_prob": 0.0} if name == "fbe_paper" else {})), RunnerConfig())
        refusals = [i for i, s in enumerate(r.trace) if s["refused"]]
        assert refusals, f"{name} never tried the wall"
        # the pose after a refused step is the pose the next decision is taken from
        repeated = [i for i in refusals if i + 1 < len(r.trace) and r.trace[i + 1]["action"] == r.trace[i]["action"]]
        assert not repeated, f"{name} repeated a refused move from the same pose at steps {repeated}"
