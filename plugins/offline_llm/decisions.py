"""The offline reasoner's judgements: which detected regions may be the target, whether the target
is identified or only sighted, the action taken when no advice is, and the seeded randomness.

It combines the text rules (`avos_plugins.offline_llm.text`) and the image matcher
(`avos_plugins.offline_llm.matching`) into the decision rules the offline kit offers queries.
"""
from __future__ import annotations

import hashlib
from typing import Any, Optional, Sequence

import numpy as np

from avos_core.types import Action
from avos_nav.geometry import same_place
from avos_plugins.offline_llm import commonsense as CS
from avos_plugins.offline_llm.matching import ImageMatcher
from avos_plugins.offline_llm.ocr import TextReader, name_match, squash
from avos_plugins.offline_llm.text import (LETTERED, canonical, context_names, floors_named, look_alikes, neighbour_classes,
                                           own_name, target_class)


class Decisions:
    """Identification, sighting and default-action rules; remembers the last scored view."""

    def __init__(self, cfg, matcher: ImageMatcher, reader: TextReader):
        self.cfg = cfg
        self.matcher = matcher
        self.reader = reader
        self._last_scored: Optional[tuple] = None
        self._named: set[int] = set()  # candidates of the last scored view whose lettering read as the target's name
        self._illegible: set[int] = set()  # posters and billboards of the last scored view on which nothing could be read

    def target_like(self, label: str, text: str, category: Optional[str], alike: bool = True) -> bool:
        """The label is the target's class, a part that shows its name, a category containing it,
        or (with `alike`) a class that looks like it from afar."""
        target = target_class(text, category)
        low = " ".join(label.lower().split())
        if low in CS.CATEGORY_CLASSES and low not in CS.CLASSES:
            return target in CS.CATEGORY_CLASSES[low]
        c = canonical(low)
        return c is not None and (c == target or (alike and c in look_alikes(target))
                                  or c in CS.PARTS.get(target or "", ()))

    def floors_agreement(self, text: str, candidate: Any) -> float:
        """1 unless the text gives the floors of a building and the candidate's whole height is in
        view (or, with `top_height`, its roof: its base on the ground may be cut off): then how close
        that height is to floors x `storey_height` + `roof_height` (0 beyond the tolerance);
        with `far_shorter_ok`, a building beyond `confirm_distance` + `confirm_slack` is only checked for
        being too tall."""
        floors = floors_named(text)
        h = getattr(candidate, "height", None)
        if floors is None or canonical(candidate.label) != "building":
            return 1.0
        want = floors * self.cfg.storey_height + self.cfg.roof_height
        top = getattr(candidate, "top", None) if self.cfg.top_height else None
        if h is None and top is not None and candidate.box[1] > 0:
            # only its base is cut off, and a building stands on the ground: its roof's height is its
            # height (up close a level camera rarely shows a building's base and roof together)
            h = top
        if h is None:
            return self._cut_agreement(candidate, want, top)
        d = self.centre_range(candidate)
        # beyond what `identify` may confirm (its range stretches when no move gets nearer): a
        # building judged from 20 m is held to its floors
        if h < want and self.cfg.far_shorter_ok and d is not None \
                and d > self.cfg.confirm_distance + self.cfg.confirm_slack:
            # from afar nearer roofs hide a building's base, so it looks shorter than it is (measured:
            # a 4-floor target 66 m off showed 4 to 8 of its 14 m); only a taller one is ruled out
            return 1.0
        return float(max(0.0, 1.0 - abs(h - want) / (self.cfg.storey_tolerance * want)))

    def _cut_agreement(self, candidate: Any, want: float, top: Optional[float]) -> float:
        """A building the top of the view cuts off is at least as tall as its highest point in view
        (`top`: `Candidate.top`, with `top_height`) and as the part in view: 0 when either (that part: its
        mask's median column at its median depth, for a level camera with the sensors' 90 degree
        horizontal field of view: f = width / 2) is taller than the floors allow (x (1 +
        `storey_tolerance`) x `cut_height_margin`); else 1."""
        margin = self.cfg.cut_height_margin
        mask, offset = getattr(candidate, "mask", None), getattr(candidate, "offset", None)
        if margin <= 0 or candidate.box[1] > 0:
            # only a building the top of the view cuts rises above the camera: one cut at the bottom
            # may show its roof from above, whose rows are depth, not height
            return 1.0
        limit = want * (1.0 + self.cfg.storey_tolerance) * margin
        if top is not None and top > limit:
            # the highest point in view stands that far above the ground: the building is taller still
            return 0.0
        if mask is None or offset is None or offset[0] <= 0:
            return 1.0
        # the median column of the mask, not the box: an oblique facade's nearest column is the
        # tallest in pixels and would overstate the height at the median depth
        cols = np.count_nonzero(mask, axis=0)
        cols = cols[cols > 0]
        if len(cols) == 0:
            return 1.0
        seen = float(np.median(cols)) * offset[0] / (0.5 * mask.shape[1])
        return 0.0 if seen > limit else 1.0

    def context_agreement(self, text: str, candidate: Any, candidates: Sequence[Any],
                          view: Optional[np.ndarray] = None) -> float:
        """1 unless the text puts the target beside something (`text.neighbour_classes`), the
        candidate is within `confirm_distance` + `confirm_slack`, and no other region of such a
        class lies next to it in the view (median points within `context_radius`, or boxes within one candidate size
        of each other at ranges within it: a lawn's median point may be far from its edge): then
        `context_missing`. From afar a neighbour may not be segmented yet. With the `view` (and
        `ocr`), a neighbour named by name ("next to Sunny Hotel") is read: lettering beside the
        candidate that reads as another name, and none as the named one, is `context_missing` too."""
        want = neighbour_classes(text) if self.cfg.context_missing < 1.0 else set()
        d = self.centre_range(candidate)
        # as far as `identify` may confirm (its range stretches when no move gets nearer)
        if not want or d is None or d > self.cfg.confirm_distance + self.cfg.confirm_slack:
            return 1.0
        x0, y0, x1, y1 = candidate.box
        m, r = max(x1 - x0, y1 - y0), self.cfg.context_radius
        beside = []
        for o in candidates:
            if o is candidate or canonical(o.label) not in want:
                continue
            a0, b0, a1, b1 = o.box
            if (o.offset is not None and candidate.offset is not None
                    and float(np.linalg.norm(np.subtract(o.offset, candidate.offset))) <= r) \
                    or (a0 <= x1 + m and a1 >= x0 - m and b0 <= y1 + m and b1 >= y0 - m
                        and (o.distance is None or abs(o.distance - candidate.distance) <= r)):
                beside.append(o)
        if not beside:
            return self.cfg.context_missing
        names = context_names(text) if view is not None and self.cfg.ocr else []
        lettered = sorted((o for o in beside
                           if canonical(o.label) in LETTERED and o.box[3] - o.box[1] >= self.cfg.ocr_min_height),
                          key=lambda o: -(o.box[2] - o.box[0]) * (o.box[3] - o.box[1]))
        other = False
        for o in lettered[: self.cfg.landmark_per_view] if names else ():
            best, elsewise, _ = self._reading(view, o, names)
            if best >= self.cfg.name_match:
                return 1.0
            other = other or elsewise
        return self.cfg.context_missing if other else 1.0

    def _reading(self, view: np.ndarray, candidate: Any, names: Sequence[str]) -> tuple[float, bool, list[str]]:
        """(best fuzzy match of the candidate's lettering with any of `names`, whether it shows
        other lettering: nothing near a name, three letters or more) and the lines read. The crop is
        its box, reaching up over a part that carries its name (`commonsense.PART_ABOVE`: a shop's
        signboard, which a segmenter labels apart from the front)."""
        x0, y0, x1, y1 = candidate.box
        y0 = max(0.0, y0 - CS.PART_ABOVE.get(canonical(candidate.label), 0.0) * (y1 - y0))
        lines = [t for t, _ in self.reader.read(view, (x0, y0, x1, y1))]
        best = max((name_match(t, n) for t in lines for n in names), default=0.0)
        return best, best < 0.5 and any(len(squash(t)) >= 3 for t in lines), lines

    @staticmethod
    def centre_range(c: Any) -> Optional[float]:
        """Metres to the object's centre: the measured range for a flat object (a sign, a shop
        front), else `reach` (the range plus half the region's width)."""
        if canonical(c.label) in CS.FLAT:
            return c.distance
        return getattr(c, "reach", c.distance)

    def scored(self, target_image: Optional[np.ndarray], view: np.ndarray, text: str, category: Optional[str],
               candidates: Sequence[Any]) -> list[tuple[int, float]]:
        """(index, appearance x size) of every target-like candidate; the last call is remembered
        because a planning answer asks `identify` and then `sighting` about the same view."""
        key = (target_image, view, text, *candidates)  # compared by identity: the same objects, not equal ones
        last = self._last_scored
        if last is not None and len(last[0]) == len(key) and all(a is b for a, b in zip(last[0], key)):
            return last[1]
        out = []
        self._named, self._illegible = set(), set()
        if target_image is not None:
            area_view = float(view.shape[0] * view.shape[1])
            for i, c in enumerate(candidates):
                if not self.target_like(c.label, text, category):
                    continue
                x0, y0, x1, y1 = c.box
                area = float(c.mask.sum()) if c.mask is not None else max(0.0, (x1 - x0) * (y1 - y0))
                size = min(1.0, area / (self.cfg.min_region_fraction * area_view))
                out.append((i, self.matcher.appearance(target_image, view, c.box, c.mask, text) * size
                            * self.floors_agreement(text, c) * self.context_agreement(text, c, candidates, view)))
        if self.cfg.ocr:
            out = self.read_names(view, text, candidates, out)
        self._last_scored = (key, out)
        return out

    def read_names(self, view: np.ndarray, text: str, candidates: Sequence[Any],
                   scored: list[tuple[int, float]]) -> list[tuple[int, float]]:
        """Scores corrected by the lettering read on the most promising legible candidates: the
        target's own name is strong evidence (`name_score`), other lettering on a same-class
        object strong counter-evidence (x `name_mismatch`); unread or illegible ones keep their score."""
        name = own_name(text)
        if not name:
            return scored
        cfg = self.cfg
        legible = []
        for i, score in scored:
            c = candidates[i]
            d = self.centre_range(c)
            if score >= cfg.ocr_min_score and d is not None and d <= cfg.ocr_range \
                    and c.box[3] - c.box[1] >= cfg.ocr_min_height:
                legible.append((score, -i, i))
        out = dict(scored)
        for _, _, i in sorted(legible, reverse=True)[: cfg.ocr_per_view]:
            best, other, lines = self._reading(view, candidates[i], (name,))
            if best >= cfg.name_match:
                out[i] = max(out[i], cfg.name_score)
                self._named.add(i)
            elif other:
                out[i] *= cfg.name_mismatch
            elif not lines and canonical(candidates[i].label) in CS.SMALL_PRINT:
                self._illegible.add(i)
        return [(i, out[i]) for i, _ in scored]

    def identify(self, target_image: Optional[np.ndarray], view: np.ndarray, text: str, category: Optional[str],
                 candidates: Sequence[Any], closer: bool = True,
                 recalled: Optional[tuple[tuple[float, float, float], float]] = None) -> tuple[bool, float, int]:
        """Best candidate by appearance x size x distance trust; identified when over the threshold and
        no farther than `confirm_distance` (a look-alike is never confirmed from afar); a target the
        text names needs its name read on it, or `unread_threshold` (with `ocr`)."""
        best, best_i, best_ok = 0.0, -1, False
        # an estimated range errs, so confirm inside the success radius; stretch it only when
        # the UAV cannot get nearer (a facade with obstacles in front of it)
        reach = self.cfg.confirm_distance + (0.0 if closer else self.cfg.confirm_slack)
        raw: dict[int, float] = {}
        for i, score in self.scored(target_image, view, text, category, candidates):
            if not self.cfg.confirm_look_alikes and not self.target_like(candidates[i].label, text, category, False):
                continue  # up close a model tells a car from a pickup truck: a look-alike is only flown to
            raw[i] = score
            d = self.centre_range(candidates[i])
            r = reach
            if i in self._named and canonical(candidates[i].label) in CS.FLAT:
                # the target's name read on a flat face: the range is measured on the face itself
                # (within a metre, where a building's centre is guessed), so it is trusted farther
                r = max(r, self.cfg.confirm_distance + self.cfg.named_slack)
            # no range: the region lies beyond the depth sensor's reach, far too far to confirm
            trust = 0.0 if d is None else min(1.0, r / max(d, 1e-6))
            if score * trust > best:
                best, best_i, best_ok = score * trust, i, d is not None and d <= r
        if best_ok and any(sc > raw[best_i] + self.cfg.rival_margin for j, sc in raw.items() if j != best_i):
            # a better match in the same view, too far to confirm: a model looking at both would not
            # call the nearer one the target, it would go and look at the other
            best_ok = False
        need = self.cfg.identify_threshold
        if self.cfg.ocr and own_name(text) and best_i not in self._named \
                and not (self.cfg.illegible_ok and best_i in self._illegible):
            # a model would not call "Jade Mart" found before reading the sign, unless the sign is
            # out of view (a facade name seen from below) and everything else matches; a face in
            # view on which no letter is legible (a poster's title is 3 pixels tall at 13 m, and the
            # level camera loses the poster nearer) neither shows nor denies the name
            need = self.cfg.unread_threshold
            tc = target_class(text, category)
            if tc in CS.PARTS or (tc in CS.LETTER_FACES and best_i >= 0 and self._whole(candidates[best_i].box, view)):
                # a shop's name is on its signboard, just above the front: in view whenever the front
                # is; a sign's is all there is to it, unless the view's edge cuts part of it off
                need = float("inf")
        if recalled is not None and best_i >= 0 and recalled[1] >= self.cfg.recall_score and need < float("inf") \
                and canonical(candidates[best_i].label) in CS.RECALLED and candidates[best_i].aim is not None \
                and same_place(candidates[best_i].aim, recalled[0]):
            need = min(need, self.cfg.recall_threshold)
        return best_ok and best >= need, float(best), best_i

    @staticmethod
    def _whole(box: Any, view: np.ndarray) -> bool:
        """Whether the box lies wholly inside the view, touching none of its edges."""
        x0, y0, x1, y1 = box
        return x0 > 0 and y0 > 0 and x1 < view.shape[1] - 1 and y1 < view.shape[0] - 1

    def sighting(self, target_image: Optional[np.ndarray], view: np.ndarray, text: str, category: Optional[str],
                 candidates: Sequence[Any]) -> tuple[int, float]:
        """(index, score) of the candidate beyond `confirm_distance`, with a range, that looks like the target
        (score over `sight_threshold`), (-1, 0.0) when none: what a model would fly closer to before confirming.
        With `far_sighting`, when none has a range, the best one past the depth sensor's clip (`beyond`)."""
        def judged(i: int) -> bool:  # in confirmation range and not identified: flying to it shows nothing new
            d = self.centre_range(candidates[i])
            return d is not None and d <= self.cfg.confirm_distance

        # a region with a range comes first: one past the depth clip, ranked with them, would hide
        # a nearer one that can be approached
        scored = [(candidates[i].offset is not None, score, i)
                  for i, score in self.scored(target_image, view, text, category, candidates)
                  if score >= self.cfg.sight_threshold and not judged(i)
                  and (candidates[i].offset is not None or (self.cfg.far_sighting and candidates[i].beyond is not None))]
        if not scored:
            return -1, 0.0
        _, score, i = max(scored)
        return i, float(score)

    def landmark(self, view: np.ndarray, text: str, candidates: Sequence[Any]) -> int:
        """Index of a candidate beyond `confirm_distance` whose lettering reads as a neighbour the
        text names ("next to Metro Pharmacy"), -1 when none: the target stands beside it, so a
        model that reads the name flies there. The `landmark_per_view` largest lettered candidates
        in `ocr_range` are read."""
        cfg = self.cfg
        names = context_names(text) if cfg.ocr and cfg.landmarks else []
        if not names:
            return -1
        legible = []
        for i, c in enumerate(candidates):
            d = self.centre_range(c)
            h = c.box[3] - c.box[1]
            if canonical(c.label) in LETTERED and d is not None and cfg.confirm_distance < d <= cfg.ocr_range \
                    and h >= cfg.ocr_min_height:
                legible.append((-h * (c.box[2] - c.box[0]), i))
        for _, i in sorted(legible)[: cfg.landmark_per_view]:
            if self._reading(view, candidates[i], names)[0] >= cfg.name_match:
                return i
        return -1

    def rng(self, *keys: Any) -> np.random.Generator:
        """A Generator seeded from the configured seed and `keys` (never from call order)."""
        digest = hashlib.sha256(":".join(map(str, (self.cfg.seed, *keys))).encode()).digest()
        return np.random.default_rng(int.from_bytes(digest[:8], "little"))

    def default_action(self, feasible: Sequence[Action], rng: np.random.Generator) -> Action:
        moves = [a for a in feasible if a is not Action.STOP]
        if self.cfg.default_action == "forward" and Action.GO_FORWARD in moves:
            return Action.GO_FORWARD
        if not moves:
            return Action.TURN_LEFT
        return moves[int(rng.integers(len(moves)))]
