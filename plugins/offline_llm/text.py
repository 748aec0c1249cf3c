"""What a target text says, by the commonsense table: the classes it names, the target's own class,
how related another class is to it, and the colours and floors it gives the target.

Text only: nothing here looks at an image. The attraction weights come from the config; the
word lists and the near-by table from `avos_plugins.offline_llm.commonsense`.
"""
from __future__ import annotations

import re
from typing import Optional, Sequence

from avos_plugins.offline_llm import commonsense as CS

_PHRASES = sorted(CS.WORDS, key=len, reverse=True)
_PHRASE_RE = re.compile(r"\b(" + "|".join(re.escape(p) for p in _PHRASES) + r")\b")
_COLOUR_RE = re.compile(r"\b(" + "|".join(sorted(CS.COLOUR_WORDS, key=len, reverse=True)) + r")\b")
_FLOORS_RE = re.compile(r"\b(\d+)\s*(?:floors|storeys|stories)\b")
_RELATION_RE = re.compile(r"\b(" + "|".join(CS.RELATION_WORDS) + r")\b")


def classes_in(text: str) -> list[tuple[int, str]]:
    """(position, class) of every class a text names, in order."""
    return [(m.start(), CS.WORDS[m.group(1)]) for m in _PHRASE_RE.finditer(text.lower())]


def canonical(label: str) -> Optional[str]:
    """The table class a label means ('parked car' -> car), or None."""
    low = " ".join(label.lower().split())
    if low in CS.CLASSES:
        return low
    found = classes_in(low)
    return found[-1][1] if found else None


_NAMED_RE = re.compile(r"\b(?:named|called)\b")


def target_class(text: str, category: Optional[str]) -> Optional[str]:
    """The class the target itself belongs to: the first class named that the category allows; in
    "A gym named Green Leaf Fitness with a blue signboard" only the words before "named" say what
    the target is (the signboard is a part of it, the name a name)."""
    allowed = CS.CATEGORY_CLASSES.get(category or "", ())
    named = _NAMED_RE.search(text)
    mentions = classes_in(text[: named.start()] if named else text)
    for _, c in mentions:
        if not allowed or c in allowed:
            return c
    if allowed:
        return allowed[0]
    return mentions[0][1] if mentions else None


def look_alikes(cls: Optional[str]) -> set[str]:
    """The classes that look like `cls` from afar (the table's look-alike groups), without `cls`."""
    out: set[str] = set()
    for group in CS.LOOK_ALIKE:
        if cls in group:
            out |= set(group)
    out.discard(cls)
    return out


def text_colours(text: str) -> list[tuple[str, ...]]:
    """The colours the text gives the target itself (not its context), as colour-name groups."""
    m = _RELATION_RE.search(text)
    subject = text[: m.start()] if m else text
    return [CS.COLOUR_WORDS[w] for w in _COLOUR_RE.findall(subject)]  # lower case only: names are Title Case


def floors_named(text: str) -> Optional[int]:
    """The floor count the text gives ("a building with 6 floors"), or None."""
    m = _FLOORS_RE.search(text.lower())
    return None if m is None else int(m.group(1))


class TextRules:
    """Commonsense relatedness of classes to a target text, weighted by the config's attractions."""

    def __init__(self, cfg):
        self.cfg = cfg

    def relatedness(self, cls: str, text: str, category: Optional[str]) -> float:
        target = target_class(text, category)
        label = " ".join(cls.lower().split())
        if label in CS.CATEGORY_CLASSES and label not in CS.CLASSES:  # a coarse label (human-design prompts) covers all its classes
            members = CS.CATEGORY_CLASSES[label]
            if target in members:
                return 1.0
            return max(self.relatedness(m, text, category) for m in members) * 0.8
        c = canonical(label)
        if c is None:
            return self.cfg.unrelated_attraction
        if c == target:
            return 1.0
        mentioned = ({k for _, k in classes_in(text)} | named_neighbour_classes(text)) - {target}
        score = self.cfg.unrelated_attraction
        if c in mentioned:
            score = max(score, self.cfg.mention_attraction)
        if c in look_alikes(target):
            score = max(score, self.cfg.look_alike_attraction)
        score = max(score, self.cfg.context_attraction * CS.NEAR.get(target or "", {}).get(c, 0.0))
        return float(score)

    def related_classes(self, text: str, category: Optional[str], max_classes: int = 10,
                        vocabulary: Sequence[str] = ()) -> list[str]:
        vocab = list(vocabulary) if vocabulary else list(CS.CLASSES)
        target = target_class(text, category)
        ranked = sorted(CS.CLASSES, key=lambda c: (-self.relatedness(c, text, category), CS.CLASSES.index(c)))
        out = [c for c in ([target] if target else []) + ranked
               if c in vocab and self.relatedness(c, text, category) > self.cfg.unrelated_attraction]
        out = list(dict.fromkeys(out))
        return out[: max(3, min(max_classes, len(out)))]


# Names are Title Case ("Oasis Tea House") or upper case ("RAINBOW BANK"); a lower-case word ends them.
_NAME = r"((?:[A-Z0-9][\w'&.-]*)(?:\s+[A-Z0-9][\w'&.-]*)*)"
_OWN_NAME = [re.compile(p) for p in (
    r"\bnamed " + _NAME,  # a shop
    r"\bwith the words? " + _NAME,  # a sign or signboard
    r"^The " + _NAME + r",",  # a named building
    r"\badvertising " + _NAME,  # a billboard
)]
_TOPIC = re.compile(r"\bposter about ([a-z][a-z ]*?)(?= posted| on | next| beside| near|$)")
_CONTEXT_NAME = re.compile(r"\b(?:next to|beside|near|on|behind|across from) (?:[a-z][\w-]* )*"
                           r"((?:[A-Z][\w'&.-]*)(?:\s+[A-Z0-9][\w'&.-]*)*)")


def own_name(text: str) -> Optional[str]:
    """The name the target itself shows ("... named Jade Mart", "... with the words CITY BANK",
    "The Lotus Post Office, ...", "A poster about summer sale"), or None for an unnamed target."""
    m = _RELATION_RE.search(text)
    subject = text[: m.start()] if m and not text.startswith("The ") else text
    for p in _OWN_NAME:
        found = p.search(subject)
        if found:
            return found.group(1)
    found = _TOPIC.search(subject)
    return found.group(1) if found else None


def context_names(text: str) -> list[str]:
    """Names of the target's neighbours the text gives ("next to Metro Pharmacy", "on the Royal
    Mansion", "next to the Smart Tv billboard"): landmarks to look for."""
    own = own_name(text)
    out = [m.group(1) for m in _CONTEXT_NAME.finditer(text) if m.group(1) != own]
    return [n for n in dict.fromkeys(out) if len(n.replace(" ", "")) >= 3]


# What carries a proper name in a city: a neighbour named without its class ("next to Star Grill",
# "on the Royal Mansion") is a shop front, its signboard or a named building.
LETTERED = ("shop", "signboard", "sign", "billboard", "poster", "building")
_NAMED_NEIGHBOUR = ("shop", "signboard")


def named_neighbour_classes(text: str) -> set[str]:
    """Classes a neighbour named without its class probably is ("next to Happy Exchange": a shop
    and its signboard; "on the Royal Mansion": a building), so that they are looked for; empty
    when the phrase gives the neighbour's class ("the Smart Tv billboard", "the sign reading EXIT")."""
    out: set[str] = set()
    own = own_name(text)
    for m in _CONTEXT_NAME.finditer(text):
        name = m.group(1)
        if name == own or len(name.replace(" ", "")) < 3:
            continue
        after = text[m.end():].split()[:1]
        if classes_in(m.group(0)) or (after and classes_in(after[0])):
            continue
        out |= {"building"} if m.group(0).startswith("on ") else set(_NAMED_NEIGHBOUR)
    return out


_BESIDE_RE = re.compile(r"\b(?:next to|beside|near|in front of|behind|parked in|in the)\b")
_EVERYWHERE = ("building", "road", "sidewalk")  # in every street view: no evidence either way


def neighbour_classes(text: str) -> set[str]:
    """Classes the text puts beside the target ("beside the lawn", "next to a white car", "next to
    Sunny Hotel": a shop or its signboard), which a view of the target up close shows too;
    buildings, roads and sidewalks are left out (every street view has them), and so is what the
    target is "on" (a poster on a wall)."""
    m = _BESIDE_RE.search(text)
    if not m:
        return set()
    rest = text[m.start():]
    return ({c for _, c in classes_in(rest)} | named_neighbour_classes(rest)) - set(_EVERYWHERE)
