"""The offline reasoner reads lettering (PP-OCR, offline) and uses names from the target text."""
from collections import Counter

import cv2
import numpy as np
import pytest

from avos_core.queries import Candidate
from avos_plugins.offline_llm import OfflineConfig, OfflineLLM
from avos_plugins.offline_llm.ocr import TextReader, name_match, squash
from avos_plugins.offline_llm.text import context_names, own_name


def sign(text: str, w: int = 360, h: int = 70, bg=(40, 40, 160), fg=(255, 255, 255)) -> np.ndarray:
    img = np.full((h, w, 3), bg, np.uint8)
    cv2.putText(img, text, (12, h - 22), cv2.FONT_HERSHEY_DUPLEX, 1.1, fg, 2, cv2.LINE_AA)
    return img


@pytest.mark.parametrize("text, own, context", [
    ("A convenience store named Jade Mart with a green signboard", "Jade Mart", []),
    ("A red signboard with the words RAINBOW BANK on the silver 3-storey building", "RAINBOW BANK", []),
    ("The Lotus Post Office, a grey building with 5 floors beside the lawn", "Lotus Post Office", []),
    ("A billboard advertising SKY AIR on poles next to the yellow fire hydrant", "SKY AIR", []),
    ("A white sign with the word CAFE on it perpendicular to the building next to the red sign reading SPA",
     "CAFE", ["SPA"]),
    ("A yellow fire hydrant next to Sunrise Bread House", None, ["Sunrise Bread House"]),
    ("A white building with 4 floors next to the Real Estate billboard", None, ["Real Estate"]),
    ("A green jeep", None, []),
])
def test_names_in_target_texts(text, own, context):
    assert own_name(text) == own
    assert context_names(text) == context


def test_name_match_is_fuzzy_and_ignores_spacing():
    assert name_match("LOTUSPOSTOFFiCE", "Lotus Post Office") == 1.0
    assert name_match("SUNHY PET SHOP", "Sunny Pet Shop") > 0.9
    assert name_match("ROVALMART", "Lotus Post Office") < 0.5
    assert name_match("", "Jade Mart") == 0.0 and squash("Jade  Mart!") == "JADEMART"


def test_reader_reads_rendered_lettering_and_counts_its_calls():
    reader = TextReader()
    reader.counters = Counter()
    lines = reader.read(sign("JADE MART"))
    assert any(name_match(t, "Jade Mart") >= 0.75 for t, _ in lines), lines
    assert reader.read(np.full((70, 360, 3), 90, np.uint8)) == []  # no lettering, nothing read
    fresh = TextReader()
    fresh.counters = Counter()
    again = reader.read(sign("JADE MART"))  # the same pixels: from the cache, the same answer and count
    assert again == lines == fresh.read(sign("JADE MART"))
    assert reader.counters["ocr_calls"] == 3 and fresh.counters["ocr_calls"] == 1


def _view_with(sign_img: np.ndarray, label: str = "signboard") -> tuple[np.ndarray, Candidate]:
    view = np.full((480, 640, 3), 120, np.uint8)
    view[200:270, 140:500] = sign_img
    mask = np.zeros((480, 640), bool)
    mask[200:270, 140:500] = True
    return view, Candidate((140, 200, 500, 270), label, 1.0, 12.0, mask, (12.0, 0.0, 0.0), None, 8.0)


def test_a_named_target_is_identified_only_where_its_name_reads():
    llm = OfflineLLM(OfflineConfig())
    text = "A blue signboard with the words JADE MART"
    right, cand = _view_with(sign("JADE MART"))
    wrong, cand2 = _view_with(sign("CITY BANK"))
    target = sign("JADE MART")
    ok, conf, idx = llm.identify(target, right, text, "sign", [cand])
    assert ok and idx == 0 and conf >= llm.cfg.name_score - 1e-9
    ok2, conf2, _ = llm.identify(target, wrong, text, "sign", [cand2])
    assert not ok2 and conf2 < llm.cfg.identify_threshold  # same colours, other lettering: counter-evidence
    _, plain, _ = OfflineLLM(OfflineConfig(ocr=False)).identify(target, wrong, text, "sign", [cand2])
    assert conf2 == pytest.approx(plain * llm.cfg.name_mismatch)  # the colour score, cut by the wrong lettering


def _at(cand: Candidate, distance: float, label: str, width: float = 8.0) -> Candidate:
    return Candidate(cand.box, label, cand.score, distance, cand.mask, (distance, 0.0, 0.0), None, width)


def test_a_flat_face_showing_the_targets_name_is_confirmed_a_little_farther():
    llm = OfflineLLM(OfflineConfig())
    text = "A blue signboard with the words JADE MART"
    view, cand = _view_with(sign("JADE MART"))
    target = sign("JADE MART")
    farther = llm.cfg.confirm_distance + 0.5 * llm.cfg.named_slack  # beyond the plain range, inside the stretch
    assert llm.identify(target, view, text, "sign", [_at(cand, farther, "signboard")])[0]
    assert not OfflineLLM(OfflineConfig(named_slack=0.0)).identify(target, view, text, "sign",
                                                                  [_at(cand, farther, "signboard")])[0]
    beyond = llm.cfg.confirm_distance + llm.cfg.named_slack + 0.5
    assert not llm.identify(target, view, text, "sign", [_at(cand, beyond, "signboard")])[0]
    # a building's range is guessed from its face (its centre lies behind it): its name earns no stretch
    named = "The Jade Mart, a blue building with 2 floors"
    assert llm.identify(target, view, named, "building", [_at(cand, llm.cfg.confirm_distance - 2, "building", 2.0)])[0]
    assert not llm.identify(target, view, named, "building", [_at(cand, farther - 1, "building", 2.0)])[0]
    # unread lettering (another name) earns nothing either
    wrong, cand2 = _view_with(sign("CITY BANK"))
    assert not llm.identify(target, wrong, text, "sign", [_at(cand2, farther, "signboard")])[0]


def test_small_print_on_which_nothing_is_legible_neither_shows_nor_denies_the_name():
    text = "A billboard advertising JADE MART"
    blank = np.full((70, 360, 3), (40, 40, 160), np.uint8)  # its lettering too small to read from here
    view, cand = _view_with(blank, "billboard")
    strict = dict(unread_threshold=0.95)  # the blank face matches its picture at 0.93
    ok, conf, _ = OfflineLLM(OfflineConfig(**strict)).identify(blank, view, text, "billboard", [cand])
    assert ok and conf < 0.95  # read, nothing legible: judged by its looks, not held to unread_threshold
    assert not OfflineLLM(OfflineConfig(**strict, illegible_ok=False)).identify(blank, view, text, "billboard", [cand])[0]
    # not read at all (no reading budget left in this view): its name may be there, unseen
    assert not OfflineLLM(OfflineConfig(**strict, ocr_per_view=0)).identify(blank, view, text, "billboard", [cand])[0]
    wrong, cand2 = _view_with(sign("CITY BANK"), "billboard")
    assert not OfflineLLM(OfflineConfig(**strict)).identify(blank, wrong, text, "billboard", [cand2])[0]  # other lettering
    # a signboard's face is its lettering: nothing legible on it is no licence to skip the name
    board, cand3 = _view_with(blank)
    assert not OfflineLLM(OfflineConfig(**strict)).identify(blank, board, "A blue signboard with the words JADE MART",
                                                            "sign", [cand3])[0]


def test_a_sign_whose_lettering_reads_as_nothing_is_never_confirmed_by_its_looks():
    llm = OfflineLLM(OfflineConfig())
    text = "A blue signboard with the words JADE MART"
    blank = np.full((70, 360, 3), (40, 40, 160), np.uint8)  # seen obliquely, nothing on it reads
    board, cand = _view_with(blank)
    ok, conf, _ = llm.identify(blank, board, text, "sign", [cand])
    assert not ok and conf > llm.cfg.unread_threshold  # it looks the part, and its face is its name
    right, cand2 = _view_with(sign("JADE MART"))
    assert llm.identify(sign("JADE MART"), right, text, "sign", [cand2])[0]
    # cut off by the bottom of the view, its lettering may lie outside it: judged by its looks
    low = np.full((480, 640, 3), 120, np.uint8)
    low[440:480, 140:500] = blank[:40]
    mask = np.zeros((480, 640), bool)
    mask[440:480, 140:500] = True
    cut = Candidate((140, 440, 500, 480), "signboard", 1.0, 12.0, mask, (12.0, 0.0, -3.0), None, 8.0)
    assert llm.identify(blank, low, text, "sign", [cut])[0]


def test_a_named_shop_is_a_shop_whatever_its_signboard():
    from avos_plugins.offline_llm.text import target_class

    assert target_class("A gym named Green Leaf Fitness with a blue signboard", "shop") == "shop"
    assert target_class("A bank named City Bank with a red signboard", "shop") == "shop"
    assert target_class("A red sign with the word BANK in white on it", None) == "sign"
    llm = OfflineLLM(OfflineConfig())
    text = "A bank named City Bank with a red signboard"
    assert llm.target_like("shop", text, "shop") and llm.target_like("signboard", text, "shop")  # its name's carrier
    assert not llm.target_like("billboard", text, "shop")  # a billboard advertising City Bank is not the bank
    # its name is on its signboard, in view with the front: a front matching its picture is not enough
    blank = np.full((70, 360, 3), (40, 40, 160), np.uint8)
    front, cand = _view_with(blank, "shop")
    assert cand.distance <= llm.cfg.confirm_distance
    ok, conf, _ = llm.identify(blank, front, "A bank named City Bank", "shop", [cand])  # no colour named
    assert not ok and conf > llm.cfg.unread_threshold
    board, cand2 = _view_with(sign("CITY BANK"))
    assert llm.identify(sign("CITY BANK"), board, text, "shop", [cand2])[0]  # read on its signboard: found


def test_a_shop_front_is_read_with_the_signboard_above_it():
    # the segmenter's "shop" is the front; its signboard, mounted just above, is another region
    text = "A tea house named Oasis Tea House with a blue signboard"
    target = sign("OASIS TEA")

    def front(name: str) -> tuple[np.ndarray, Candidate]:
        view = np.full((480, 640, 3), 120, np.uint8)
        view[200:270, 140:500] = sign(name)
        view[270:400, 140:500] = (40, 40, 160)
        mask = np.zeros((480, 640), bool)
        mask[270:400, 140:500] = True
        return view, Candidate((140, 270, 500, 400), "shop", 1.0, 12.0, mask, (12.0, 0.0, 0.0), None, 8.0)

    llm = OfflineLLM(OfflineConfig())
    view, cand = front("OASIS TEA")
    ok, conf, _ = llm.identify(target, view, text, "shop", [cand])
    assert ok and conf >= llm.cfg.name_score - 1e-9  # its name, read on the signboard above the front
    view, cand = front("CITY BANK")
    _, wrong, _ = llm.identify(target, view, text, "shop", [cand])
    _, plain, _ = OfflineLLM(OfflineConfig(ocr=False)).identify(target, view, text, "shop", [cand])
    assert wrong == pytest.approx(plain * llm.cfg.name_mismatch)  # another shop's name: ruled out from afar


@pytest.mark.parametrize("text, classes", [
    ("A silver building with 10 floors next to Star Grill", {"shop", "signboard"}),
    ("A red poster on the Royal Mansion", {"building"}),
    ("A white building with 4 floors next to the Real Estate billboard", set()),  # the phrase names its class
    ("A silver building with 12 floors next to the red sign reading ENTRANCE", set()),
    ("A bakery named Willow Bakery with a purple signboard", set()),  # its own name, not a neighbour's
])
def test_a_neighbour_named_without_its_class_is_looked_for(text, classes):
    from avos_plugins.offline_llm.text import named_neighbour_classes

    assert named_neighbour_classes(text) == classes
    llm = OfflineLLM(OfflineConfig())
    for c in classes:  # mentioned: detected and attractive like any class the text names
        assert llm.relatedness(c, text, "facility") == pytest.approx(llm.cfg.mention_attraction)


def test_a_named_neighbour_read_from_afar_is_flown_to():
    from avos_core.types import Action
    from avos_plugins.prpsearcher.queries import PlanningQuery

    llm = OfflineLLM(OfflineConfig())
    text = "A red fire hydrant next to Happy Exchange"
    view, _ = _view_with(sign("HAPPY EXCHANGE"))
    mask = np.zeros((480, 640), bool)
    mask[200:270, 140:500] = True
    far = Candidate((140, 200, 500, 270), "signboard", 1.0, 45.0, mask, (45.0, 0.0, 0.0), None, 8.0)
    feasible = (Action.GO_FORWARD, Action.TURN_LEFT, Action.GO_UP)
    assert llm.landmark(view, text, [far]) == 0
    q = PlanningQuery(text, view, feasible, None, "facility", None, None, [far], "stop", "t", 5)
    a = llm.ask(q, Counter())
    assert (a.action, a.source, a.candidate) == (Action.GO_FORWARD, "landmark", 0)
    other, _ = _view_with(sign("CITY BANK"))
    assert llm.landmark(other, text, [far]) == -1  # other lettering: no landmark
    near = Candidate(far.box, "signboard", 1.0, 10.0, mask, (10.0, 0.0, 0.0), None, 8.0)
    assert llm.landmark(view, text, [near]) == -1  # already beside it: the view decides, nothing to fly to
    assert OfflineLLM(OfflineConfig(landmarks=False)).landmark(view, text, [far]) == -1



def test_readings_on_disk_serve_a_later_reader_the_same_answer(tmp_path, monkeypatch):
    monkeypatch.setenv("AVOS_CACHE", str(tmp_path))
    first = TextReader(store=True)
    first.counters = Counter()
    lines = first.read(sign("JADE MART"))
    blank = first.read(np.full((70, 360, 3), 90, np.uint8))
    assert lines and blank == [] and first.store.path.parent == tmp_path / "ocr"

    later = TextReader(store=True)  # another process's or run's reader: an empty memory cache
    later.counters = Counter()

    def no_engine(rgb):
        raise AssertionError("the store should have answered")

    later._run = no_engine
    assert later.read(sign("JADE MART")) == lines and later.read(np.full((70, 360, 3), 90, np.uint8)) == []
    assert later.counters["ocr_calls"] == first.counters["ocr_calls"] == 2  # counted as asked, served or not
    assert all(type(t) is str and type(c) is float for t, c in later.read(sign("JADE MART")))


def test_the_store_is_named_by_the_engine_and_a_broken_one_is_skipped(tmp_path, monkeypatch):
    from avos_plugins.offline_llm import ocr

    monkeypatch.setenv("AVOS_CACHE", str(tmp_path))
    here = TextReader(0.6, store=True).store.path
    assert here == TextReader(0.6, store=True).store.path
    assert TextReader(0.5, store=True).store.path != here  # another minimum confidence kept
    monkeypatch.setitem(ocr.ENGINE_OPTIONS, "det_limit_side_len", 736)
    assert TextReader(0.6, store=True).store.path != here  # another engine option
    monkeypatch.setattr(ocr, "_cpu_features", lambda: "SSE2")
    monkeypatch.setitem(ocr.ENGINE_OPTIONS, "det_limit_side_len", 960)
    assert TextReader(0.6, store=True).store.path != here  # another instruction set
    (tmp_path / "ocr").write_text("not a folder")  # nothing can be stored there
    reader = TextReader(store=True)
    assert reader.read(sign("JADE MART")) and reader.store.broken


def test_a_neighbour_named_by_name_is_read_beside_the_candidate():
    llm = OfflineLLM(OfflineConfig())
    text = "A red fire hydrant next to Sunny Hotel"
    hydrant = Candidate((300, 300, 330, 360), "fire hydrant", 1.0, 10.0, None, (10.0, 0.0, -3.0))

    def beside(board):
        view = np.full((480, 640, 3), 120, np.uint8)
        view[200:270, 140:500] = board
        return view, Candidate((140, 200, 500, 270), "signboard", 1.0, 12.0, None, (12.0, 1.0, 0.0))

    miss = llm.cfg.context_missing
    right, board = beside(sign("SUNNY HOTEL"))
    assert llm.decisions.context_agreement(text, hydrant, [hydrant, board], right) == 1.0
    wrong, board = beside(sign("CITY BANK"))
    assert llm.decisions.context_agreement(text, hydrant, [hydrant, board], wrong) == miss < 1.0
    assert llm.decisions.context_agreement(text, hydrant, [hydrant, board]) == 1.0  # no view: the class check alone
    blank, board = beside(np.full((70, 360, 3), (40, 40, 160), np.uint8))
    assert llm.decisions.context_agreement(text, hydrant, [hydrant, board], blank) == 1.0  # nothing legible: no evidence
    assert OfflineLLM(OfflineConfig(ocr=False)).decisions.context_agreement(text, hydrant, [hydrant, board], wrong) == 1.0
