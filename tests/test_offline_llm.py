"""The offline reasoner: the answer_offline protocol, commonsense attraction, OpenCV identification."""
from collections import Counter
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from avos_core.errors import AvosError
from avos_core.queries import Candidate, Query, TargetIdentificationQuery
from avos_nav.queries import RelatedSemanticsQuery
from avos_plugins.prpsearcher.queries import Advice, AttractionQuery, PlanningQuery
from avos_core.types import Action
from avos_plugins.offline_llm import OfflineConfig, OfflineLLM
from avos_plugins.offline_llm import commonsense as CS


def scene_with(colour, box=(40, 30, 80, 70), size=(120, 160)):
    img = np.full((*size, 3), 120, np.uint8)
    img[:, :, 2] = 90
    x0, y0, x1, y1 = box
    img[y0:y1, x0:x1] = colour
    mask = np.zeros(size, bool)
    mask[y0:y1, x0:x1] = True
    return img, mask


@pytest.fixture
def llm():
    return OfflineLLM(OfflineConfig())


def test_any_query_with_answer_offline_is_answered(llm):
    @dataclass
    class FrontierScore(Query):
        kind: ClassVar[str] = "frontier_score"
        labels: tuple

        def answer_offline(self, kit):
            return [kit.relatedness(lbl, "a red car", "vehicle") for lbl in self.labels]

    c = Counter()
    assert llm.ask(FrontierScore(("car", "tree")), c)[0] == 1.0
    assert c["llm_calls"] == 1 and c["llm_calls_frontier_score"] == 1

    class Opaque(Query):
        kind = "opaque"

    with pytest.raises(AvosError, match="answer_offline"):
        llm.ask(Opaque(), Counter())


def test_commonsense_attraction(llm):
    text = "Black car parked next to the wall"
    scores = llm.ask(AttractionQuery(("car", "building", "police car", "parking lot", "tree"), text, None, "vehicle"),
                     Counter())
    assert scores["car"] == 1.0
    assert scores["building"] == pytest.approx(0.8)  # "next to the wall" makes the wall attractive
    assert 0.5 < scores["police car"] < scores["building"]  # a look-alike: maybe the target from afar
    assert scores["parking lot"] < 0.5 and scores["tree"] < scores["parking lot"]
    related = llm.ask(RelatedSemanticsQuery(text, None, "vehicle"), Counter())
    assert related[0] == "car" and "building" in related and 3 <= len(related) <= 10


def test_appearance_separates_colours_and_identify_needs_size_and_distance(llm):
    target, _ = scene_with((200, 30, 30))
    red, mask = scene_with((200, 30, 30))
    blue, _ = scene_with((30, 30, 200))
    box = (40, 30, 80, 70)
    assert llm.appearance(target, red, box, mask) > 0.6 > llm.appearance(target, blue, box, mask) + 0.3
    near = Candidate(box, "car", 0.9, 8.0, mask)
    assert llm.identify(target, red, "a red car", "vehicle", [near])[0]
    assert not llm.identify(target, blue, "a red car", "vehicle", [near])[0]
    far = Candidate(box, "car", 0.9, 90.0, mask)
    assert not llm.identify(target, red, "a red car", "vehicle", [far])[0]  # a look-alike from afar is not confirmed
    tiny = np.zeros_like(mask)
    tiny[50, 50] = True
    assert not llm.identify(target, red, "a red car", "vehicle", [Candidate((50, 50, 51, 51), "car", 0.9, 8.0, tiny)])[0]
    assert not llm.identify(target, red, "a red car", "vehicle", [Candidate(box, "tree", 0.9, 8.0, mask)])[0]
    q = TargetIdentificationQuery("a red car", red, target, "vehicle", [near])
    assert llm.ask(q, Counter()).identified
    beyond_depth = Candidate(box, "car", 0.9, None, mask)  # no depth reading: beyond the sensor's range
    assert not llm.identify(target, red, "a red car", "vehicle", [beyond_depth])[0]


def test_text_colours_describe_the_target_not_its_context(llm):
    assert llm.text_colours("A red fire hydrant next to a yellow jeep") == [("red",)]
    assert llm.text_colours("A blue and white pickup truck") == [("blue",), ("white",)]
    assert llm.text_colours("The Silver Science Hall, a white building with 10 floors") == [("white",)]
    assert llm.text_colours("A bench beside the lawn") == []
    red, mask = scene_with((200, 30, 30))
    shares = llm.colour_shares(red, mask)
    assert shares[CS.COLOUR_NAMES.index("red")] == pytest.approx(1.0)
    target, _ = scene_with((200, 30, 30))
    blue, _ = scene_with((30, 30, 200))
    box = (40, 30, 80, 70)
    # the same pixels score lower when the text names a colour the region does not show
    assert llm.appearance(target, red, box, mask, "a blue car") < llm.appearance(target, red, box, mask, "a red car")
    assert llm.text_colour_agreement("a red car", red, mask) == 1.0
    assert llm.text_colour_agreement("a red car", blue, mask) == 0.0


def test_floors_check_uses_the_height_in_view(llm):
    def building(height):
        return Candidate((0, 0, 10, 10), "building", 1.0, 15.0, None, (15.0, 0.0, 0.0), height)

    text = "A grey building with 4 floors"
    assert llm.floors_agreement(text, building(16.0)) == pytest.approx(1.0)  # 4 x 3.5 m and the roof's 2 m
    assert llm.floors_agreement(text, building(30.0)) == 0.0
    assert llm.floors_agreement(text, building(None)) == 1.0  # cut off by the image edge: no evidence
    assert llm.floors_agreement("A grey building", building(30.0)) == 1.0


def test_a_candidate_near_by_needs_what_the_text_puts_beside_the_target(llm):
    from avos_plugins.offline_llm.text import neighbour_classes

    assert neighbour_classes("A silver cabinet beside the lawn") == {"lawn"}
    assert neighbour_classes("A red fire hydrant next to Sunny Hotel") == {"shop", "signboard"}
    assert neighbour_classes("A poster about pipeline repair posted on a wall on the grey 3-storey building") == set()
    text = "A silver cabinet beside the lawn"

    def region(label, box, d, left=0.0):
        return Candidate(box, label, 1.0, d, None, (d, left, 0.0))

    cabinet = region("cabinet", (300, 300, 340, 360), 10.0)
    lawn_at_side = Candidate((554, 415, 640, 480), "lawn", 1.0, 11.0, None, (10.0, -4.0, 0.0))  # 4 m off, 200 px in the picture
    lawn_beside = region("lawn", (330, 350, 600, 420), 12.0, -30.0)  # a wide lawn: its median point far off
    lawn_far_off = region("lawn", (0, 0, 100, 60), 12.0, 11.0)  # other side of the view, 11 m to the left
    lawn_behind = region("lawn", (330, 350, 600, 420), 60.0)  # beside it in the picture, far behind it
    assert llm.decisions.context_agreement(text, cabinet, [cabinet, lawn_beside]) == 1.0
    assert llm.decisions.context_agreement(text, cabinet, [cabinet, lawn_at_side]) == 1.0
    for others in ([], [lawn_far_off], [lawn_behind], [region("tree", lawn_beside.box, 12.0)]):
        assert llm.decisions.context_agreement(text, cabinet, [cabinet, *others]) == llm.cfg.context_missing < 1.0
    far = region("cabinet", (300, 300, 310, 315), 40.0)
    assert llm.decisions.context_agreement(text, far, [far]) == 1.0  # from afar a neighbour may not be segmented yet
    assert llm.decisions.context_agreement("A silver cabinet", cabinet, [cabinet]) == 1.0
    assert OfflineLLM(OfflineConfig(context_missing=1.0)).decisions.context_agreement(text, cabinet, [cabinet]) == 1.0


def test_a_target_seen_from_afar_is_approached_not_confirmed(llm):
    target, _ = scene_with((200, 30, 30))
    red, mask = scene_with((200, 30, 30))
    box = (40, 30, 80, 70)
    feasible = (Action.GO_FORWARD, Action.TURN_LEFT, Action.GO_DOWN, Action.GO_LEFT)

    def q(offset, distance):
        cand = Candidate(box, "car", 0.9, distance, mask, offset)
        return PlanningQuery("a red car", red, feasible, target, "vehicle", None, None, [cand], "stop", "t", 0)

    ahead = llm.ask(q((40.0, 2.0, -3.0), 40.2), Counter())
    assert (ahead.action, ahead.source, ahead.identified) == (Action.GO_FORWARD, "approach", False)
    below = llm.ask(q((4.0, 0.0, -24.0), 24.3), Counter())
    assert below.action is Action.GO_DOWN
    left = llm.ask(q((3.0, 22.0, 0.0), 22.2), Counter())
    assert left.action is Action.GO_LEFT
    near = llm.ask(q((12.0, 0.0, -3.0), 12.4), Counter())
    assert near.identified and near.action is Action.STOP


def test_a_small_target_is_judged_where_the_next_move_would_lose_it_below_the_view(llm):
    """A bus station 18.5 m off (its centre, estimated), 4.4 m below: Go Forward, the only move that gets
    nearer, lands 8.5 m off with the station under the level camera's lower edge; the view now shows it
    whole, so it is judged from here (with `confirm_slack`), as when no move gets nearer."""
    target, _ = scene_with((200, 30, 30))
    red, mask = scene_with((200, 30, 30))
    fov = (45.0, 36.87)

    def q(low, feasible):
        cand = Candidate((40, 30, 80, 70), "car", 0.9, 18.5, mask, (18.5, 0.0, -4.4), 2.6, 3.0, None, 2.6, low)
        return PlanningQuery("a red car", red, feasible, target, "vehicle", None, None, [cand], "stop", "t", 0, fov=fov)

    ahead = (Action.GO_FORWARD, Action.GO_UP, Action.TURN_LEFT)
    a = llm.ask(q((18.0, 0.0, -5.8), ahead), Counter())
    assert a.identified and a.action is Action.STOP
    # without the corner (or with it out of view already) the approach flies on, as before
    assert llm.ask(q(None, ahead), Counter()).action is Action.GO_FORWARD
    assert llm.ask(q((18.0, 0.0, -40.0), ahead), Counter()).action is Action.GO_FORWARD
    # Go Down gets nearer and keeps it whole in view: the nearer view judges it
    assert not llm.ask(q((18.0, 0.0, -5.8), ahead + (Action.GO_DOWN,)), Counter()).identified


def test_planning_follows_the_appendix_rule_deterministically(llm):
    view, _ = scene_with((30, 30, 200))
    feasible = (Action.GO_FORWARD, Action.TURN_LEFT, Action.GO_UP)

    def q(p, explore, step):
        return PlanningQuery("a red car", view, feasible, view, "vehicle", Advice(Action.GO_UP, p),
                             Advice(Action.TURN_LEFT, 0.2) if explore else None, [], "stop", "t1", step)

    # the prompt's "Inspiration" is followed (inspiration = 1) whatever the exploitation advice says
    assert all(llm.ask(q(1.0, True, s), Counter()).action is Action.TURN_LEFT for s in range(10))
    assert all(llm.ask(q(1.0, False, s), Counter()).action is Action.GO_UP for s in range(10))
    llm = OfflineLLM(OfflineConfig(inspiration=0.0))  # the exploration advice only when exploitation is not taken
    assert all(llm.ask(q(1.0, True, s), Counter()).action is Action.GO_UP for s in range(10))
    assert all(llm.ask(q(0.0, True, s), Counter()).action is Action.TURN_LEFT for s in range(10))
    assert all(llm.ask(q(0.0, False, s), Counter()).action is Action.GO_FORWARD for s in range(10))
    picks = [llm.ask(q(0.5, True, s), Counter()).source for s in range(200)]
    assert 60 < picks.count("exploitation") < 140
    again = [llm.ask(q(0.5, True, s), Counter()).source for s in range(200)]
    assert picks == again
    other = OfflineLLM(OfflineConfig(seed=1, inspiration=0.0))
    assert [other.ask(q(0.5, True, s), Counter()).source for s in range(200)] != picks


def test_bad_offline_config_is_one_line(llm):
    with pytest.raises(AvosError, match="default_action"):
        OfflineLLM(OfflineConfig(default_action="dance"))
    with pytest.raises(AvosError, match="rival_margin"):
        OfflineLLM(OfflineConfig(rival_margin=-0.1))


def test_an_approach_never_turns_away_from_what_it_sees_ahead(llm):
    target, _ = scene_with((200, 30, 30))
    red, mask = scene_with((200, 30, 30))
    cand = Candidate((40, 30, 80, 70), "car", 0.9, 61.0, mask, (60.0, 12.0, 0.0))
    # no translation is feasible: turning toward a place in view only swings back next step
    turns = (Action.TURN_LEFT, Action.TURN_RIGHT)
    a = llm.ask(PlanningQuery("a red car", red, turns, target, "vehicle", None, None, [cand], "stop", "t", 0), Counter())
    assert a.source != "approach"
    # the onward moves the planner offers exclude undoing the last move: Go Left was just undone
    feasible = (Action.GO_FORWARD, Action.GO_LEFT, Action.TURN_LEFT)
    q = PlanningQuery("a red car", red, feasible, target, "vehicle", None, None, [cand], "stop", "t", 0,
                      onward=(Action.GO_LEFT, Action.TURN_LEFT))
    assert llm.ask(q, Counter()).action is Action.GO_LEFT


def test_a_far_building_is_only_ruled_out_for_being_too_tall(llm):
    def building(height, d):
        return Candidate((0, 0, 10, 10), "building", 1.0, d, None, (d, 0.0, 0.0), height)

    text = "A light blue building with 4 floors"
    # 66 m off, nearer roofs hide its base: 6 of its 14 m show, which says nothing against it
    assert llm.floors_agreement(text, building(6.0, 66.0)) == 1.0
    assert llm.floors_agreement(text, building(40.0, 66.0)) == 0.0  # taller than 4 floors from anywhere
    assert llm.floors_agreement(text, building(6.0, 12.0)) == 0.0  # up close the whole height counts
    # as far as it may be confirmed (17 + 3 m, when no move gets nearer) it is held to its floors
    assert llm.floors_agreement(text, building(6.0, llm.cfg.confirm_distance + llm.cfg.confirm_slack)) == 0.0
    strict = OfflineLLM(OfflineConfig(far_shorter_ok=False))
    assert strict.floors_agreement(text, building(6.0, 66.0)) == 0.0


def test_a_buildings_roof_above_the_ground_gives_its_height_when_the_view_cuts_its_base(llm):
    def seen(top, rows=(100, 480), d=12.0):  # its base below the view, or its top above it
        mask = np.zeros((480, 640), bool)
        mask[rows[0]:rows[1], 100:300] = True
        return Candidate((100, rows[0], 300, rows[1]), "building", 1.0, d, mask, (d, 0.0, 0.0), None, top=top)

    text = "A pink building with 3 floors"  # 3 x 3.5 m and its roof: 12.5 m
    assert llm.floors_agreement(text, seen(12.3)) > 0.9  # its roof at 12.3 m: three floors
    assert llm.floors_agreement(text, seen(15.6)) < 0.3  # four floors
    assert llm.floors_agreement(text, seen(6.0)) == 0.0  # two floors at most
    assert OfflineLLM(OfflineConfig(top_height=False)).floors_agreement(text, seen(15.6)) == 1.0  # unknown height
    # the top of the view cuts it off: its highest point in view is only a lower bound
    assert llm.floors_agreement(text, seen(12.0, (0, 300))) == 1.0
    assert llm.floors_agreement(text, seen(20.0, (0, 300))) == 0.0  # already taller than three floors allow


def test_a_building_cut_off_by_the_view_is_ruled_out_when_its_visible_part_is_too_tall(llm):
    def cut(rows, ahead, slant=0):  # the top of the view cuts it off: height unknown, only a lower bound
        mask = np.zeros((480, 640), bool)
        mask[:rows, 100:300] = True
        if slant:  # an oblique facade: its nearest columns are the tallest in pixels
            mask[:480, 100:100 + slant] = True
        return Candidate((100, 0, 300, 480 if slant else rows), "building", 1.0, ahead, mask, (ahead, 0.0, 0.0), None)

    text = "A grey building with 4 floors"  # 14 m, ruled out above 14 x 1.35 = 18.9 m
    assert llm.floors_agreement(text, cut(480, 16.0)) == 0.0  # 480 px at 16 m: at least 24 m in view
    assert llm.floors_agreement(text, cut(300, 16.0)) == 1.0  # 15 m in view: could be the 4 floors
    assert llm.floors_agreement(text, cut(300, 16.0, slant=40)) == 1.0  # the median column decides, not the box
    assert OfflineLLM(OfflineConfig(cut_height_margin=0)).floors_agreement(text, cut(480, 16.0)) == 1.0
    below = np.zeros((480, 640), bool)
    below[20:, 100:300] = True  # cut at the bottom only: its rows may be a roof seen from above
    roof = Candidate((100, 20, 300, 480), "building", 1.0, 16.0, below, (16.0, 0.0, 0.0), None)
    assert llm.floors_agreement(text, roof) == 1.0


def test_a_look_alike_past_the_depth_clip_is_flown_to_only_when_nothing_in_range_is(llm):
    target, _ = scene_with((200, 30, 30))
    red, mask = scene_with((200, 30, 30))
    feasible = (Action.GO_FORWARD, Action.TURN_LEFT, Action.GO_LEFT, Action.GO_RIGHT)
    # no range (past the clip): only the point on its ray at the clip, 100 m off to the left
    far = Candidate((40, 30, 80, 70), "car", 0.9, None, mask, None, beyond=(70.0, 71.0, 2.0))
    near = Candidate((40, 30, 80, 70), "car", 0.9, 40.0, mask, (40.0, -3.0, 0.0))

    def ask(llm, *cands):
        return llm.ask(PlanningQuery("a red car", red, feasible, target, "vehicle", None, None, list(cands), "stop",
                                     "t", 0), Counter())

    a = ask(llm, far)
    assert (a.source, a.action, a.identified) == ("approach", Action.GO_LEFT, False)  # flown to, never confirmed
    a = ask(llm, far, near)
    assert (a.source, a.candidate, a.action) == ("approach", 1, Action.GO_FORWARD)  # a ranged sighting comes first
    assert ask(OfflineLLM(OfflineConfig(far_sighting=False)), far).source != "approach"
    assert far.aim == far.beyond and near.aim == near.offset


def test_a_strong_sighting_pursued_is_not_dropped_for_a_weaker_one_elsewhere(llm):
    target, _ = scene_with((200, 30, 30))
    red, mask = scene_with((200, 30, 30))
    feasible = (Action.GO_FORWARD, Action.TURN_LEFT, Action.GO_LEFT, Action.GO_RIGHT)
    cand = Candidate((40, 30, 80, 70), "car", 0.9, 40.0, mask, (40.0, -3.0, 0.0))
    score = llm.sighting(target, red, "a red car", "vehicle", [cand])[1]
    pursued = (60.0, 40.0, 0.0)  # the earlier sighting: ahead and to the left

    def ask(llm, probability, at=pursued):
        return llm.ask(PlanningQuery("a red car", red, feasible, target, "vehicle", None, None, [cand], "stop", "t", 0,
                                     pursuit=Advice(Action.GO_LEFT, probability), recalled=(at, probability)), Counter())

    a = ask(llm, score)
    assert (a.source, a.candidate, a.action, a.confidence) == ("approach", 0, Action.GO_FORWARD, score)
    assert ask(llm, score + llm.cfg.pursuit_margin + 0.01).source == "pursuit"  # it looked more like the target
    assert ask(llm, 1.0, at=(38.0, -1.0, 1.0)).source == "approach"  # the pursued place itself, seen again
    assert ask(OfflineLLM(OfflineConfig(pursuit_margin=float("inf"))), 1.0).source == "approach"


def test_a_building_sighted_whole_from_afar_is_confirmed_at_its_place_up_close(llm, monkeypatch):
    view, mask = scene_with((200, 30, 30))
    # up close a facade scores under identify_threshold: the target image shows the whole building
    monkeypatch.setattr(llm.decisions, "scored", lambda *a, **k: [(0, 0.55)])

    def identify(label, recalled):
        cand = Candidate((40, 30, 80, 70), label, 0.9, 12.0, mask, (12.0, 1.0, 0.0))
        return llm.identify(view, view, "a red building with 4 floors", "building", [cand], recalled=recalled)[0]

    assert not identify("building", None)
    assert identify("building", ((14.0, -1.0, 1.0), 0.85))  # the place sighted at 0.85, reached
    assert not identify("building", ((14.0, -1.0, 1.0), llm.cfg.recall_score - 0.05))  # a weak sighting
    assert not identify("building", ((40.0, 30.0, 0.0), 0.85))  # another place
    assert not identify("car", ((14.0, -1.0, 1.0), 0.85))  # a near view shows all of a car: it judges


def test_a_near_look_alike_is_not_confirmed_while_a_better_match_farther_off_is_in_view(llm, monkeypatch):
    """Task 862 of the development set ("a pink building with 3 floors"): a neighbour 7 m off scored 0.78
    and was confirmed, the target 26 m off scored 0.84 in the same view; the planning answer now flies to it."""
    view, mask = scene_with((200, 30, 30))
    near = Candidate((0, 0, 60, 120), "building", 0.9, 7.4, mask, (7.0, 2.0, 0.0))
    far = Candidate((70, 40, 90, 120), "building", 0.9, 25.9, mask, (25.0, -5.0, 0.0))
    text = "a pink building with 3 floors"

    def identified(scores, cands):
        monkeypatch.setattr(llm.decisions, "scored", lambda *a, **k: scores)
        return llm.identify(view, view, text, "building", cands)[0]

    assert identified([(0, 0.78)], [near])
    assert not identified([(0, 0.78), (1, 0.84)], [near, far])
    assert identified([(0, 0.78), (1, 0.81)], [near, far])  # within rival_margin: no better match
    plan = PlanningQuery(text, view, (Action.GO_FORWARD, Action.TURN_LEFT), view, "building", None, None, [near, far],
                         "stop", "t", 0)
    monkeypatch.setattr(llm.decisions, "scored", lambda *a, **k: [(0, 0.78), (1, 0.84)])
    answer = llm.ask(plan, Counter())
    assert (answer.action, answer.source, answer.identified) == (Action.GO_FORWARD, "approach", False)
    off = OfflineLLM(OfflineConfig(rival_margin=float("inf")))
    monkeypatch.setattr(off.decisions, "scored", lambda *a, **k: [(0, 0.78), (1, 0.84)])
    assert off.identify(view, view, text, "building", [near, far])[0]


def test_a_region_past_the_depth_clip_gets_the_point_on_its_ray_at_the_clip():
    from avos_core.types import Detections, Intrinsics, Observation, Pose
    from avos_nav.queries import candidate_from_detection

    intr = Intrinsics(640, 480, 320.0, 320.0, 320.0, 240.0)
    depth = np.full((480, 640), 100.0, np.float32)  # all past the clip
    depth[:, :320] = 30.0  # the left half in range
    pose = Pose(0.0, 0.0, 10.0, 90.0, 0.0)  # heading north
    obs = Observation(np.zeros((480, 640, 3), np.uint8), depth, pose, intr, max_depth=100.0)
    masks = np.zeros((2, 480, 640), bool)
    masks[0, 230:250, 600:620] = True  # right of centre, on the horizon, no range
    masks[1, 230:250, 100:120] = True  # in range
    det = Detections(masks, np.array([[600, 230, 620, 250], [100, 230, 120, 250]], float), ["car", "car"],
                     np.array([0.9, 0.9]))
    far, near = candidate_from_detection(det, 0, obs), candidate_from_detection(det, 1, obs)
    assert far.distance is None and far.offset is None
    a, l, u = far.beyond
    assert abs(np.hypot(np.hypot(a, l), u) - 100.0) < 1e-6 and a > 0 and l < 0 and abs(u) < 1.0  # ahead, to the right
    assert abs(np.degrees(np.arctan2(-l, a)) - np.degrees(np.arctan2(290.0, 320.0))) < 0.1
    assert near.beyond is None and near.offset is not None and near.aim == near.offset


def test_a_look_alike_is_flown_to_but_never_confirmed(llm):
    target, _ = scene_with((200, 30, 30))
    red, mask = scene_with((200, 30, 30))

    def identify(llm, label, distance):
        cand = Candidate((40, 30, 80, 70), label, 0.9, distance, mask, (distance, 0.0, -2.0))
        return llm.identify(target, red, "a red pickup truck", "vehicle", [cand])[0]

    assert identify(llm, "truck", 12.0) and not identify(llm, "car", 12.0)  # up close a car is not a pickup truck
    assert identify(OfflineLLM(OfflineConfig(confirm_look_alikes=True)), "car", 12.0)
    assert llm.sighting(target, red, "a red pickup truck", "vehicle",
                        [Candidate((40, 30, 80, 70), "car", 0.9, 60.0, mask, (60.0, 0.0, -2.0))])[0] == 0  # still flown to
