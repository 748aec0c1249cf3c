"""The offline kit: what the offline reasoner offers a query's ``answer_offline(kit)``.

A query answers itself offline with these helpers only, so a new query type in any plugin works
offline with no change to the offline plugin; an answer may use only what the query carries.
"""
from __future__ import annotations

from typing import Any, Optional, Protocol, Sequence

import numpy as np

from avos_core.queries import Candidate
from avos_core.types import Action


class OfflineKit(Protocol):
    """What the offline reasoner offers a query's `answer_offline` (no network, no ground truth).

    - ``vocabulary``: the city object classes its commonsense table knows
    - ``target_class(text, category)``: the class the target itself belongs to, or None
    - ``related_classes(text, category, max_classes, vocabulary)``: classes that help find the target
    - ``relatedness(cls, text, category)``: commonsense relatedness of a class to the target, in [0, 1]
    - ``appearance(target_image, image, box=None, mask=None, text="")``: OpenCV colour + local-feature
      similarity of the target image to an image (region), with the colours `text` names, in [0, 1]
    - ``identify(target_image, view, text, category, candidates, closer=True, recalled=None)``: (identified, confidence, index);
      ``closer=False`` says no move brings the agent nearer, so the confirmation range may stretch to the success radius;
      ``recalled`` is the (offset, score) of the place last sighted, which a building standing there is confirmed by
    - ``sighting(target_image, view, text, category, candidates)``: (index, score) of the candidate that
      looks like the target at any distance, (-1, 0.0) when none
    - ``pursuit_margin``: a new sighting replaces the one pursued only when it scores at least the pursued one's less this
    - ``target_like(label, text, category)``: whether a detected label is the target's class or a look-alike
    - ``default_action(feasible, rng)``: the documented action when no advice is taken
    - ``rng(*keys)``: a numpy Generator seeded from the configured seed and the keys
    - ``inspiration``: the probability that an answer follows exploration advice the prompt carries
    """

    vocabulary: Sequence[str]
    inspiration: float
    pursuit_margin: float

    def target_class(self, text: str, category: Optional[str]) -> Optional[str]: ...

    def related_classes(self, text: str, category: Optional[str], max_classes: int = 10,
                        vocabulary: Sequence[str] = ()) -> list[str]: ...

    def relatedness(self, cls: str, text: str, category: Optional[str]) -> float: ...

    def appearance(self, target_image: np.ndarray, image: np.ndarray, box: Any = None, mask: Any = None,
                   text: str = "") -> float: ...

    def identify(self, target_image: Optional[np.ndarray], view: np.ndarray, text: str, category: Optional[str],
                 candidates: Sequence[Candidate], closer: bool = True,
                 recalled: Optional[tuple[tuple[float, float, float], float]] = None) -> tuple[bool, float, int]: ...

    def sighting(self, target_image: Optional[np.ndarray], view: np.ndarray, text: str, category: Optional[str],
                 candidates: Sequence[Candidate]) -> tuple[int, float]: ...

    def target_like(self, label: str, text: str, category: Optional[str]) -> bool: ...

    def default_action(self, feasible: Sequence[Action], rng: np.random.Generator) -> Action: ...

    def rng(self, *keys: Any) -> np.random.Generator: ...
