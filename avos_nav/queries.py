"""Queries several methods share, and what turns a detection into a candidate region."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, ClassVar, Optional

import numpy as np

from avos_core.queries import LIST_SPLIT, Candidate, ParseError, Query, json_in, norm_class, strip_fence
from avos_nav.geometry import ray_offset, region_geometry
from avos_nav.offline import OfflineKit


def candidate_from_detection(det: Any, i: int, obs: Any) -> Candidate:
    """Detection `i` of `det` with its range, offset, height, width, top and near low corner from the
    agent's own depth sensor; a region wholly past the sensor's clip gets the point on its middle ray at the clip (`beyond`)."""
    mask = det.mask(i)
    box = tuple(float(b) for b in det.boxes[i])
    rng, off, height, width, top, low = region_geometry(obs.depth, obs.intrinsics, obs.pose, mask, obs.max_depth)
    beyond = None
    if rng is None and mask.any():
        beyond = ray_offset(0.5 * (box[0] + box[2]), 0.5 * (box[1] + box[3]), obs.intrinsics, obs.pose, obs.max_depth)
    return Candidate(box, det.labels[i], float(det.scores[i]), rng, mask, off, height, width, beyond, top, low)


@dataclass
class RelatedSemanticsQuery(Query):
    """E_s: 3..10 object classes, visible from a distance, that help find the target (paper eq. 1)."""

    kind: ClassVar[str] = "related_semantics"
    target_text: str
    target_image: Optional[np.ndarray] = None
    category: Optional[str] = None
    min_classes: int = 3
    max_classes: int = 10
    vocabulary: tuple[str, ...] = ()  # classes the segmenter knows (a hint; may be empty)

    def variables(self) -> dict[str, str]:
        return {"target_text": self.target_text, "category": self.category or "unknown",
                "min_classes": str(self.min_classes), "max_classes": str(self.max_classes),
                "vocabulary": ", ".join(self.vocabulary)}

    def images(self) -> dict[str, np.ndarray]:
        return {"target": self.target_image} if self.target_image is not None else {}

    def parse(self, text: str) -> list[str]:
        data = json_in(text)
        if isinstance(data, dict):
            data = next((v for v in data.values() if isinstance(v, list)), list(data))
        items = [str(x) for x in data] if isinstance(data, list) else LIST_SPLIT.split(" " + strip_fence(text))
        out: list[str] = []
        for it in items:
            c = norm_class(str(it).split(":")[-1])
            if c and not c.isdigit() and len(c) <= 40 and len(c.split()) <= 4 and c not in out:
                out.append(c)
        if not out:
            raise ParseError(f"no object classes in reply {text[:80]!r}")
        return out[: self.max_classes]

    def fallback(self) -> list[str]:
        words = self.target_text.lower()
        found = [v for v in self.vocabulary if re.search(r"\b" + re.escape(v) + r"s?\b", words)]
        return found or ([self.category] if self.category else [])

    def answer_offline(self, kit: OfflineKit) -> list[str]:
        return kit.related_classes(self.target_text, self.category, self.max_classes, self.vocabulary)
