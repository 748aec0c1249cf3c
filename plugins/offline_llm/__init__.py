"""The offline reasoner: answers every typed query with commonsense tables and OpenCV, no network.

Registered as ``llm`` ``offline``. It answers a query by calling ``query.answer_offline(self)``
(the protocol of `avos_nav.offline.OfflineKit`), so it only ever sees what the query
carries: texts, the target image, the current view and its candidate regions, the advice.
Deterministic for a seed: randomness comes from `rng(*keys)`, seeded by the seed and keys
the query passes (task id, step), never from call order.
"""
from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass
from typing import Any, Optional, Sequence

import numpy as np

from avos_core.config import POSITIVE, check_ranges, one_of, result_neutral
from avos_core.errors import AvosError
from avos_core.hookspecs import hookimpl
from avos_core.interfaces import LLM
from avos_core.types import Action

from avos_plugins.offline_llm import commonsense as CS
from avos_plugins.offline_llm import matching, text
from avos_plugins.offline_llm.decisions import Decisions
from avos_plugins.offline_llm.matching import ImageMatcher
from avos_plugins.offline_llm.ocr import TextReader
from avos_plugins.offline_llm.text import TextRules

DEFAULT_ACTIONS = ("forward", "random")


@dataclass
class OfflineConfig:
    """Options of the offline reasoner."""

    seed: int = 0  # seeds every random choice (with the task id and step the query carries)
    identify_threshold: float = 0.65  # confidence needed to call the target identified (calibrated on the development sample: 0.6 -> 4 false stops of 60, 0.65 -> 1)
    sight_threshold: float = 0.5  # score at which a candidate at any range is worth flying to (a false sighting costs steps, not the episode)
    confirm_look_alikes: bool = False  # a look-alike's label (a car for "a pickup truck") may be confirmed; false: it is only flown to
    far_sighting: bool = True  # when nothing in range is sighted, fly along the ray toward a look-alike past the depth sensor's clip (no range)
    min_region_fraction: float = 0.0003  # a candidate smaller than this share of the view is trusted less
    confirm_slack: float = 3.0  # metres the confirmation range stretches when no move brings the UAV nearer, or each that does would lose its base below the view (at most the 20 m success radius)
    named_slack: float = 2.0  # metres the confirmation range stretches for a flat candidate (a sign, a shop front) on which the target's name was read (its range errs by under a metre)
    rival_margin: float = 0.05  # a candidate in confirmation range is not confirmed while a farther one in the same view scores more than this above it (inf: off)
    confirm_distance: float = 17.0  # metres to the object's centre (`Decisions.centre_range`); farther ones are never confirmed (3 m inside the 20 m success radius: the range is estimated)
    target_crop: float = 0.6  # central share of the target image taken as the target's appearance
    local_weight: float = 0.1  # weight of the ORB match rate vs colour; 0 skips ORB (faster; measured in docs/prpsearcher.md: a few more false stops)
    text_colour_weight: float = 0.3  # weight of "has the colours the text names" when the text names colours
    text_colour_share: float = 0.12  # share of a region in a named colour that counts as full agreement
    storey_height: float = 3.5  # metres per floor, to check "a building with N floors" against a region's height
    roof_height: float = 2.0  # metres a building rises above its floors x storey_height (a taller ground floor, the parapet; citysim's: 2 to 3)
    storey_tolerance: float = 0.35  # relative height error at which the floor check rejects a building
    cut_height_margin: float = 1.0  # a building cut off by the image edge whose part in view exceeds its floors' height x (1 + storey_tolerance) x this is ruled out; 0: off
    top_height: bool = True  # a building's highest point in view, above the ground, is its height when only its base is cut off and a lower bound when its top is (the floors check)
    far_shorter_ok: bool = True  # beyond confirm_distance + confirm_slack (as far as identify confirms) a building that looks shorter than its floors is not ruled out (nearer roofs hide its base)
    context_missing: float = 0.7  # factor on a candidate in confirmation range when nothing the text puts beside the target ("beside the lawn") is in view next to it, or its lettering names another than "next to Sunny Hotel"; 1: off
    context_radius: float = 10.0  # metres between a candidate and a neighbour beside it (median points; ranges, for regions next to it in the picture)
    recall_score: float = 0.8  # a place sighted at this score or more, reached and seen again, is confirmed at recall_threshold
    recall_threshold: float = 0.45  # confidence that confirms the candidate at a place sighted earlier at recall_score (up close a facade scores lower than the whole building did from afar)
    pursuit_margin: float = 0.1  # a new sighting replaces the one pursued only when it scores at least the pursued one's score less this (a look-alike glimpsed on the way does not win over a strong sighting); inf: any sighting replaces it
    inspiration: float = 1.0  # probability that a planning answer follows the exploration advice when the prompt carries it (the IPT "Inspiration"), before the exploitation advice
    default_action: str = one_of("forward", DEFAULT_ACTIONS)  # when no advice is taken: forward (Go Forward if feasible) or random
    mention_attraction: float = 0.8  # attraction of a class the target text mentions ("next to the wall")
    look_alike_attraction: float = 0.6  # attraction of a class that looks like the target's from afar
    context_attraction: float = 0.55  # scale of the table's near-by weights (max 0.8 -> 0.44, below the exploitation threshold)
    unrelated_attraction: float = 0.05  # attraction of a class the table does not relate to the target
    ocr: bool = True  # read the lettering on candidates of the target's class (PP-OCR); false: colours and shape only
    ocr_range: float = 100.0  # metres within which a candidate's lettering is read (the depth clip: a facade name is legible from afar)
    ocr_min_height: int = 10  # pixels a candidate's box must be tall for its lettering to be read
    ocr_min_score: float = 0.15  # appearance score a candidate needs before it is worth reading
    ocr_per_view: int = 2  # candidates read per view at most, best-scored first (a reading costs ~0.1 s)
    ocr_cache: bool = result_neutral(True)  # keep readings on disk ($AVOS_CACHE/ocr, else ~/.cache/avos/ocr) for later processes and runs
    name_match: float = 0.75  # fuzzy match of a reading with the target's name that counts as the name
    name_score: float = 0.9  # score of a candidate showing the target's name
    illegible_ok: bool = True  # a poster or billboard on which nothing at all was read needs identify_threshold, not unread_threshold (its lettering is small print)
    unread_threshold: float = 0.85  # score a named target needs when its name was not read on it (out of view, too small)
    name_mismatch: float = 0.1  # factor on a candidate showing other lettering than the target's name
    landmarks: bool = True  # read lettered candidates for the neighbours the text names ("next to Metro Pharmacy") and fly to one read (with `ocr`)
    landmark_per_view: int = 2  # lettered candidates read per view for a named neighbour, largest first (to fly to it, or beside a candidate to check it)

    def validate(self) -> None:
        score, share, metres = ">= 0 (a score; above 1: never)", "0..1", ">= 0 metres"
        check_ranges(self, {
            **{k: (0, None, score) for k in ("identify_threshold", "sight_threshold", "recall_score", "recall_threshold",
                                             "unread_threshold", "ocr_min_score", "name_match")},
            "pursuit_margin": (0, None, ">= 0 (.inf: any sighting replaces the pursued one)"),
            **{k: (0, 1, share) for k in ("min_region_fraction", "local_weight", "text_colour_weight", "text_colour_share",
                                          "context_missing", "inspiration", "name_score", "name_mismatch",
                                          "mention_attraction", "look_alike_attraction", "context_attraction",
                                          "unrelated_attraction")},
            **{k: (0, None, metres) for k in ("confirm_slack", "named_slack", "confirm_distance", "roof_height",
                                              "cut_height_margin", "context_radius", "ocr_range")},
            "storey_height": (POSITIVE, None, "> 0 metres"), "storey_tolerance": (0, None, ">= 0"),
            **{k: (0, None, ">= 0") for k in ("ocr_min_height", "ocr_per_view", "landmark_per_view")},
            "target_crop": (POSITIVE, 1, "(0, 1], a share of the target image"),
            "rival_margin": (0, None, ">= 0, a score difference (.inf: off)"), "seed": (0, None, ">= 0")})


class OfflineLLM(LLM):
    """Commonsense + OpenCV answers to typed queries (see docs/prpsearcher.md).

    Composes the text rules (`text`), the image matcher (`matching`) and the decision rules
    (`decisions`); its methods are the offline kit (`avos_nav.offline.OfflineKit`) a query's
    `answer_offline` uses.
    """

    name = "offline"
    Config = OfflineConfig

    def __init__(self, cfg: OfflineConfig):
        super().__init__(cfg)
        self.vocabulary = CS.CLASSES
        self.inspiration = cfg.inspiration
        self.pursuit_margin = cfg.pursuit_margin
        self.text = TextRules(cfg)
        self.images = ImageMatcher(cfg)
        self.reader = TextReader(store=cfg.ocr_cache)
        self.decisions = Decisions(cfg, self.images, self.reader)
        # concurrent episode slots share this object: its caches and the ORB detector are not
        # thread-safe, and offline answers are CPU-bound, so serialising them costs nothing
        self._lock = threading.RLock()

    # -- the LLM interface --------------------------------------------------------------
    def ask(self, query: Any, counters: Counter) -> Any:
        kind = getattr(query, "kind", type(query).__name__)
        answer = getattr(query, "answer_offline", None)
        if answer is None:
            raise AvosError(f"llm 'offline' cannot answer query kind {kind!r}: {type(query).__name__} "
                            f"has no answer_offline(kit) method (see docs/prpsearcher.md, 'The offline protocol')")
        counters["llm_calls"] += 1
        counters[f"llm_calls_{kind}"] += 1
        with self._lock:
            self.reader.counters = counters  # OCR calls count in the asking episode
            try:
                return answer(self)
            finally:
                self.reader.counters = None

    # -- kit: text (avos_plugins.offline_llm.text) ----------------------------------------------
    classes_in = staticmethod(text.classes_in)
    canonical = staticmethod(text.canonical)
    target_class = staticmethod(text.target_class)
    text_colours = staticmethod(text.text_colours)

    def relatedness(self, cls: str, text: str, category: Optional[str]) -> float:
        return self.text.relatedness(cls, text, category)

    def related_classes(self, text: str, category: Optional[str], max_classes: int = 10,
                        vocabulary: Sequence[str] = ()) -> list[str]:
        return self.text.related_classes(text, category, max_classes, vocabulary)

    # -- kit: images (avos_plugins.offline_llm.matching) ----------------------------------------
    colour_shares = staticmethod(matching.colour_shares)

    def text_colour_agreement(self, text: str, rgb: np.ndarray, mask: Optional[np.ndarray]) -> Optional[float]:
        return self.images.text_colour_agreement(text, rgb, mask)

    def appearance(self, target_image: np.ndarray, image: np.ndarray, box: Any = None, mask: Any = None,
                   text: str = "") -> float:
        return self.images.appearance(target_image, image, box, mask, text)

    # -- kit: decisions (avos_plugins.offline_llm.decisions) ------------------------------------
    def target_like(self, label: str, text: str, category: Optional[str]) -> bool:
        return self.decisions.target_like(label, text, category)

    def floors_agreement(self, text: str, candidate: Any) -> float:
        return self.decisions.floors_agreement(text, candidate)

    def identify(self, target_image: Optional[np.ndarray], view: np.ndarray, text: str, category: Optional[str],
                 candidates: Sequence[Any], closer: bool = True,
                 recalled: Optional[tuple[tuple[float, float, float], float]] = None) -> tuple[bool, float, int]:
        return self.decisions.identify(target_image, view, text, category, candidates, closer, recalled)

    def sighting(self, target_image: Optional[np.ndarray], view: np.ndarray, text: str, category: Optional[str],
                 candidates: Sequence[Any]) -> tuple[int, float]:
        return self.decisions.sighting(target_image, view, text, category, candidates)

    def landmark(self, view: np.ndarray, text: str, candidates: Sequence[Any]) -> int:
        return self.decisions.landmark(view, text, candidates)

    def rng(self, *keys: Any) -> np.random.Generator:
        return self.decisions.rng(*keys)

    def default_action(self, feasible: Sequence[Action], rng: np.random.Generator) -> Action:
        return self.decisions.default_action(feasible, rng)


@hookimpl
def register_llms(register):
    register(OfflineLLM)
