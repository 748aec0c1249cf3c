"""Typed queries: prompts render from variables(), tolerant parsing of real replies, fallbacks."""
import string
from pathlib import Path

import numpy as np
import pytest

from avos_core.queries import Candidate, ParseError, TargetIdentificationQuery, find_action
from avos_nav.queries import RelatedSemanticsQuery
from avos_plugins.prpsearcher.queries import Advice, AttractionQuery, PlanningQuery
from avos_core.cli import config_dirs
from avos_core.types import Action

VIEW = np.zeros((4, 4, 3), np.uint8)


def all_queries():
    return [
        RelatedSemanticsQuery("a red car next to the wall", VIEW, "vehicle"),
        AttractionQuery(("car", "parking lot"), "a red car", VIEW, "vehicle"),
        TargetIdentificationQuery("a red car", VIEW, VIEW, "vehicle", [Candidate((0, 0, 2, 2), "car", 0.9, 12.0)]),
        PlanningQuery("a red car", VIEW, (Action.GO_FORWARD, Action.TURN_LEFT), VIEW, "vehicle",
                      Advice(Action.GO_FORWARD, 0.8), Advice(Action.TURN_LEFT, 0.2)),
    ]


@pytest.mark.parametrize("q", all_queries(), ids=lambda q: q.kind)
def test_every_query_has_a_template_that_renders(q):
    text = next(d / "prompts" / f"{q.kind}.txt" for d in config_dirs() if (d / "prompts" / f"{q.kind}.txt").exists()).read_text()
    rendered = string.Template(text).substitute(q.variables())
    assert "$" not in rendered and len(rendered) > 40
    assert all(isinstance(v, np.ndarray) for v in q.images().values())


def test_related_semantics_parsing():
    q = RelatedSemanticsQuery("a red car")
    assert q.parse("car. parking lot. road. tree.") == ["car", "parking lot", "road", "tree"]
    assert q.parse("1. Car\n2. Parking lot\n3. The road") == ["car", "parking lot", "road"]
    assert q.parse('```json\n["car", "tree"]\n```') == ["car", "tree"]
    assert q.parse("Related objects: car, police car; bus station") == ["car", "police car", "bus station"]
    assert len(q.parse(", ".join(f"thing{i}" for i in range(15)))) == 10
    with pytest.raises(ParseError):
        q.parse("   ")


def test_attraction_parsing_forms():
    q = AttractionQuery(("car", "tree", "road"), "x")
    assert q.parse('{"car": 0.9, "tree": "0.2"}') == {"car": 0.9, "tree": 0.2, "road": 0.0}
    assert q.parse("Car: 0.90\ntree - 30%\nroad: 0.1") == {"car": 0.9, "tree": 0.3, "road": 0.1}
    assert q.parse("0.9, 0.2, 0.1") == {"car": 0.9, "tree": 0.2, "road": 0.1}
    with pytest.raises(ParseError):
        q.parse("I cannot say")
    assert q.fallback() == {"car": 0.5, "tree": 0.5, "road": 0.5}


def test_identification_parsing():
    q = TargetIdentificationQuery("x", VIEW)
    assert q.parse("Yes, confidence 0.8").identified
    assert not q.parse("No, the target is not visible").identified
    assert q.parse('{"identified": true, "confidence": 0.7}').confidence == pytest.approx(0.7)
    with pytest.raises(ParseError):
        q.parse("hmm")


def test_planning_parsing_and_feasibility():
    q = all_queries()[3]
    assert q.parse("I think the best action is **go_forward**.").action is Action.GO_FORWARD
    assert q.parse('{"action": "TURN LEFT", "identified": false}').action is Action.TURN_LEFT
    assert q.parse("Not Go Forward; Turn Left.").action is Action.TURN_LEFT
    stop = q.parse("Stop")
    assert stop.action is Action.STOP and stop.identified
    with pytest.raises(ParseError):
        q.parse("Go Up")  # not feasible: re-asked
    with pytest.raises(ParseError):
        q.parse("fly somewhere")
    assert q.parse('{"action": "Go Forward", "identified": "yes"}').action is Action.STOP


def test_planning_fallbacks():
    q = all_queries()[3]
    assert q.fallback().action is Action.GO_FORWARD  # the default: the exploitation advice
    q.fallback_mode = "exploration"
    assert q.fallback().action is Action.TURN_LEFT
    q.fallback_mode = "stop"
    assert q.fallback().action is Action.STOP  # only when chosen


def test_find_action_last_mention_wins():
    assert find_action("go up or go down? I pick GO DOWN") is Action.GO_DOWN
    assert find_action("nothing") is None
