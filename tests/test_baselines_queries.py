"""The baseline queries: prompts render, real-looking replies parse, bad ones raise, offline answers."""
import string
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "support"))

from baseline_fakes import FakeKit  # noqa: E402

from avos_plugins.baselines.queries import (QUERY_KINDS, DirectionScoreQuery, FrontierScoreQuery,  # noqa: E402
                                        MatrixActionQuery, ViewValueQuery, WMNavPlanQuery)
from avos_core.queries import ParseError  # noqa: E402
from avos_core.types import Action  # noqa: E402

PROMPTS = Path(__file__).resolve().parent.parent / "plugins" / "baselines" / "conf" / "prompts"  # the baselines own their prompts
IMG = np.full((8, 8, 3), 30, np.uint8)


def samples():
    return [
        FrontierScoreQuery("a red car", [["car", "road"], ["tree"]], "vehicle"),
        DirectionScoreQuery("a red car", IMG, IMG, ["ahead-left", "ahead", "ahead-right"]),
        WMNavPlanQuery("a red car", IMG, IMG, "left", 7.0),
        MatrixActionQuery("a red car", [[".", "1"], ["U", "#"]], {"1": "car"}, [("car", 10.0, "ahead-right")], 5.0,
                          [Action.GO_FORWARD, Action.TURN_LEFT]),
        ViewValueQuery("a red car", IMG, IMG),
    ]


@pytest.mark.parametrize("q", samples(), ids=lambda q: q.kind)
def test_every_prompt_template_renders_from_the_query(q):
    text = (PROMPTS / f"{q.kind}.txt").read_text()
    rendered = string.Template(text).substitute(q.variables())
    assert "$" not in rendered and q.target_text in rendered
    assert q.kind in QUERY_KINDS


def test_frontier_scores_parse_and_reject():
    q = FrontierScoreQuery("a red car", [["car"], ["tree"], []])
    assert q.parse("1: 0.8\n2: 0.10\n3: 0") == [0.8, 0.1, 0.0]
    assert q.parse("Frontier 1 - 0.5\nFrontier 2 - 0.2\nFrontier 3 - 0.05") == [0.5, 0.2, 0.05]
    with pytest.raises(ParseError):
        q.parse("1: 0.8\n2: 0.1")
    with pytest.raises(ParseError):
        q.parse("1: 8\n2: 0.1\n3: 0")
    assert q.answer_offline(FakeKit()) == [1.0, 0.0, 0.0]


def test_direction_scores_parse_and_offline_use_labels():
    q = DirectionScoreQuery("a red car", IMG, IMG, ["l", "c", "r"], [IMG, IMG, IMG], [["car"], [], ["building"]])
    assert q.parse("1: 7\n2: 3\n3: 10") == [7.0, 3.0, 10.0]
    with pytest.raises(ParseError):
        q.parse("1: 11\n2: 3\n3: 1")
    got = q.answer_offline(FakeKit(related={"building": 0.0}))
    assert got[0] == 10.0 and got[0] >= got[1]


def test_wmnav_plan_parse():
    q = WMNavPlanQuery("a red car", IMG, IMG, "ahead", 8.0)
    p = q.parse("Subtask: approach the parking lot ahead\nTarget visible: no")
    assert p.subtask.startswith("approach") and not p.target_visible
    assert q.parse("**Subtask**: fly left\n**Target visible**: Yes").target_visible
    with pytest.raises(ParseError):
        q.parse("I would fly ahead.")


def test_matrix_action_takes_the_last_action_line_and_checks_feasibility():
    q = MatrixActionQuery("a red car", [["U"]], {}, [], 5.0, [Action.GO_FORWARD, Action.TURN_LEFT])
    a = q.parse("Step 1: the car is ahead.\nAction: Turn Left\nOn second thought...\nAction: go_forward")
    assert a.action is Action.GO_FORWARD and "Step 1" in a.reasoning
    with pytest.raises(ParseError):
        q.parse("Action: Go Up")  # not feasible
    with pytest.raises(ParseError):
        q.parse("fly somewhere")


def test_matrix_action_offline_heads_for_the_related_landmark():
    q = MatrixActionQuery("a red car next to a building", [["U"]], {"1": "car", "2": "tree"},
                          [("tree", 5.0, "ahead"), ("car", 30.0, "left")], 5.0,
                          [Action.GO_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT])
    a = q.answer_offline(FakeKit())
    assert a.action is Action.TURN_LEFT and "car" in a.reasoning
    q.landmarks = [("tree", 5.0, "left")]
    assert q.answer_offline(FakeKit()).action is Action.GO_FORWARD  # nothing related: explore ahead
    q.actions = q.actions + [Action.GO_DOWN]
    q.altitude_m, q.landmarks = 40.0, [("car", 4.0, "ahead", 2.0)]
    assert q.answer_offline(FakeKit()).action is Action.GO_DOWN  # right there but far below


def test_matrix_action_offline_never_undoes_its_last_move_and_explores_open_ground():
    moves = [Action.GO_FORWARD, Action.GO_UP, Action.GO_LEFT, Action.GO_RIGHT, Action.TURN_LEFT, Action.TURN_RIGHT]
    # the car is on the right but the UAV just turned left: turning back is the loop it must avoid
    q = MatrixActionQuery("a red car", [["U"]], {"1": "car"}, [("car", 30.0, "right")], 5.0, moves,
                          previous_action=Action.TURN_LEFT)
    assert q.answer_offline(FakeKit()).action is Action.GO_RIGHT
    q.previous_action = None
    assert q.answer_offline(FakeKit()).action is Action.TURN_RIGHT
    q.landmarks = [("car", 30.0, "behind-left")]
    assert q.answer_offline(FakeKit()).action is Action.TURN_LEFT
    # blocked ahead: climb over rather than turn away from the landmark
    q.actions, q.landmarks = [a for a in moves if a is not Action.GO_FORWARD], [("car", 30.0, "ahead")]
    assert q.answer_offline(FakeKit()).action is Action.GO_UP
    # nothing related: the quarter of the matrix with the most unvisited cells (here on the left)
    grid = [["*"] * 6 for _ in range(6)]
    for r in range(6):
        grid[r][0] = grid[r][1] = "."
    grid[3][3] = "U"
    q = MatrixActionQuery("a red car", grid, {}, [], 5.0, moves)
    assert q.open_direction() == "left"
    a = q.answer_offline(FakeKit())
    assert a.action is Action.TURN_LEFT and "left" in a.reasoning


def test_view_value_parse():
    q = ViewValueQuery("a red car", IMG, IMG)
    assert q.parse("0.35") == 0.35
    assert q.parse("Score: 7") == 0.7
    with pytest.raises(ParseError):
        q.parse("high")
    assert 0.0 <= q.answer_offline(FakeKit()) <= 1.0
