"""Typed LLM queries: the `Query` contract, reply-parsing helpers, and the query of the shared
stop rule (`TargetIdentificationQuery`, asked by `avos_core.identify`).

A query carries its inputs; a chat MLLM renders it with the prompt template
``<prompts dir>/<kind>.txt`` (``string.Template`` syntax: ``$name``) filled from `variables()`
plus the images from `images()`, and turns the reply into the typed answer with `parse()`;
the offline reasoner answers the same query object directly through its
``answer_offline(kit)`` (the kit: `avos_nav.offline.OfflineKit`). `parse` raises `ParseError`
on a reply it cannot use; after the configured re-asks the LLM returns `fallback()`.
Queries of one method live in its plugin; queries several methods share in `avos_nav.queries`.
"""
from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any, ClassVar, Optional, Sequence

import numpy as np

from avos_core.types import Action


class ParseError(ValueError):
    """The model's reply does not answer the query."""


class Query:
    """Base of every typed query."""

    kind: ClassVar[str] = ""

    def variables(self) -> dict[str, str]:
        """Template variables (strings) for the prompt."""
        return {}

    def images(self) -> dict[str, np.ndarray]:
        """Named RGB images sent with the prompt, in order."""
        return {}

    def parse(self, text: str) -> Any:
        """The typed answer from a model's reply; raises ParseError."""
        raise NotImplementedError

    def fallback(self) -> Any:
        """The answer used when every attempt failed to parse."""
        raise NotImplementedError


LIST_SPLIT = re.compile(r"[,;\n]+|\.(?=\s|$)|(?:^|\s)\d+[.)](?=\s)")
_ARTICLE = re.compile(r"^(?:\d+[.)]\s*|[-*•]\s*|the\s+|an?\s+)+")
NUMBER = r"(-?\d+(?:\.\d+)?)\s*(%?)"


def strip_fence(text: str) -> str:
    t = text.strip()
    m = re.search(r"```(?:json)?\s*(.*?)```", t, re.S)
    return m.group(1).strip() if m else t


def json_in(text: str) -> Any:
    t = strip_fence(text)
    for opener, closer in (("{", "}"), ("[", "]")):
        i, j = t.find(opener), t.rfind(closer)
        if i >= 0 and j > i:
            try:
                return json.loads(t[i:j + 1])
            except ValueError:
                continue
    return None


def fraction(value: str, pct: str) -> float:
    v = float(value)
    if pct or v > 1.0:
        v = v / 100.0 if v <= 100.0 else 1.0
    return float(np.clip(v, 0.0, 1.0))


def norm_class(text: str) -> str:
    t = " ".join(str(text).strip().strip("'\"`*").lower().split())
    return _ARTICLE.sub("", t).strip(" .:-")


def bool_word(text: str) -> Optional[bool]:
    t = text.lower()
    if re.search(r"\b(not (?:yet )?(?:found|identified|visible|seen)|no|false|cannot|can't)\b", t):
        return False
    if re.search(r"\b(yes|true|found|identified|visible)\b", t):
        return True
    return None


def find_action(text: str, allowed: Sequence[Action] = tuple(Action)) -> Optional[Action]:
    """The action a free-text reply names (any case, underscores, extra words); the last one wins."""
    t = " " + " ".join(re.sub(r"[_\-*`\"']", " ", text).lower().split()) + " "
    best, pos = None, -1
    for a in allowed:
        for m in re.finditer(r"\b" + re.escape(a.value.lower()) + r"\b", t):
            if m.start() > pos:
                best, pos = a, m.start()
    return best


@dataclass
class Candidate:
    """A region of the current view that may be the target (from the segmenter)."""

    box: tuple[float, float, float, float]  # x0, y0, x1, y1 pixels
    label: str
    score: float = 1.0
    distance: Optional[float] = None  # median range to the region, metres (the agent's own depth sensor)
    mask: Optional[np.ndarray] = None  # HxW bool
    offset: Optional[tuple[float, float, float]] = None  # median (ahead, left, up) metres from the agent, level frame
    height: Optional[float] = None  # metres from the region's lowest to highest point; None when the view cuts it off
    width: Optional[float] = None  # horizontal extent of the region's points, metres
    beyond: Optional[tuple[float, float, float]] = None  # no range (past the depth clip): (ahead, left, up) of the point at the clip on the region's middle ray
    top: Optional[float] = None  # metres above the ground (z = 0) of the region's highest points in view: its height when the view cuts off only its base, a lower bound when it cuts off its top
    low: Optional[tuple[float, float, float]] = None  # (ahead, left, up) of its near low corner (nearest and lowest points, median left): what a nearer level camera loses first

    @property
    def aim(self) -> Optional[tuple[float, float, float]]:
        """Where to fly to reach the region: its offset, else the point at the depth clip toward it."""
        return self.offset if self.offset is not None else self.beyond

    @property
    def reach(self) -> Optional[float]:
        """Range to the object's middle, roughly: a wall 15 m away belongs to a building whose centre is
        about half its width farther (success is judged at the object's centre)."""
        return None if self.distance is None else self.distance + 0.5 * (self.width or 0.0)

    def describe(self) -> str:
        x0, y0, x1, y1 = (int(round(v)) for v in self.box)
        d = f", about {self.distance:.0f} m away" if self.distance is not None else \
            (f", beyond {np.linalg.norm(self.beyond):.0f} m" if self.beyond is not None else "")
        if self.offset is not None:
            a, l, u = self.offset
            d += (f" ({abs(a):.0f} m {'ahead' if a >= 0 else 'behind'}, {abs(l):.0f} m {'left' if l >= 0 else 'right'}, "
                  f"{abs(u):.0f} m {'above' if u >= 0 else 'below'})")
        if self.height is not None:
            d += f", {self.height:.0f} m tall"
        return f"{self.label} at [{x0}, {y0}, {x1}, {y1}]{d}"


@dataclass
class Identification:
    """Answer of `TargetIdentificationQuery`."""

    identified: bool
    confidence: float = 0.0
    candidate: int = -1  # index into the query's candidates, -1 when none


@dataclass
class TargetIdentificationQuery(Query):
    """Is the target in the current view? Optionally with the segmenter's candidate regions."""

    kind: ClassVar[str] = "target_identification"
    target_text: str
    view: np.ndarray
    target_image: Optional[np.ndarray] = None
    category: Optional[str] = None
    candidates: list[Candidate] = field(default_factory=list)

    def variables(self) -> dict[str, str]:
        cands = "; ".join(f"{i}: {c.describe()}" for i, c in enumerate(self.candidates)) or "none"
        return {"target_text": self.target_text, "category": self.category or "unknown", "candidates": cands}

    def images(self) -> dict[str, np.ndarray]:
        out = {"target": self.target_image} if self.target_image is not None else {}
        out["view"] = self.view
        return out

    def parse(self, text: str) -> Identification:
        data = json_in(text)
        if isinstance(data, dict):
            flag = data.get("identified", data.get("found", data.get("target_identified")))
            conf = data.get("confidence", 1.0 if flag else 0.0)
            if isinstance(flag, str):
                flag = bool_word(flag)
            if isinstance(flag, bool):
                try:
                    conf_v = float(conf)
                except (TypeError, ValueError):
                    conf_v = 1.0 if flag else 0.0
                return Identification(flag, float(np.clip(conf_v, 0, 1)), int(data.get("candidate", -1) or -1))
        flag = bool_word(text)
        if flag is None:
            raise ParseError(f"reply does not say whether the target is identified: {text[:80]!r}")
        m = re.search(r"confidence\D{0,5}" + NUMBER, text.lower())
        conf = fraction(m.group(1), m.group(2)) if m else (1.0 if flag else 0.0)
        return Identification(flag, conf)

    def fallback(self) -> Identification:
        return Identification(False, 0.0)

    def answer_offline(self, kit: Any) -> Identification:
        ok, conf, idx = kit.identify(self.target_image, self.view, self.target_text, self.category, self.candidates)
        return Identification(ok, conf, idx)
