"""Target texts in the style of the published ones, and the look-alike analysis behind them.

Two objects look alike when they share a *look*: class plus what an image shows of it (name,
colour, storeys). A target without look-alikes is unique (easy, medium); a hard target has
look-alikes and is described with a context that none of them has ("the white garbage station
next to the parking lot"), taken from the city's `attrs["near_ids"]` (objects within 8 m).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

VEHICLES = ("car", "police car", "truck", "jeep")
CONTEXT_SKIP = ("road", "sidewalk", "pole", "tree")  # too common to tell anything apart


def look(o) -> tuple:
    """What a target image shows of an object, as a hashable key."""
    if o.cls == "building":
        return (o.cls, o.name) if o.name else (o.cls, o.color, o.attrs.get("floors"))
    if o.cls in ("billboard", "poster"):
        return (o.cls, o.name)
    if o.cls in ("shop", "signboard", "sign"):
        return (o.cls, o.name, o.color)
    if o.cls in VEHICLES:
        return (o.cls, o.color, o.attrs.get("cargo_color"))
    return (o.cls, o.color)


def look_groups(city, margin: float = 20.0) -> dict[int, list[int]]:
    """For every target-category object of the scene, the ids of the other objects with the same look.

    The scene is its bounds grown by `margin` (the success radius): an agent flies inside the
    bounds, and what it can mistake for the target within the success radius is an object in there.
    """
    sc = city.scene
    lo = np.array([sc.x_min - margin, sc.y_min - margin])
    hi = np.array([sc.x_max + margin, sc.y_max + margin])
    groups: dict[tuple, list[int]] = {}
    for o in city.objects:
        if o.category and np.all((o.center[:2] >= lo) & (o.center[:2] <= hi)):
            groups.setdefault(look(o), []).append(o.id)
    return {i: [j for j in ids if j != i] for ids in groups.values() for i in ids}


def _context_objects(city, o) -> list:
    """Objects near `o` worth naming, nearest first, without `o`'s own parts and owners."""
    own = {o.attrs.get(k) for k in ("signboard", "shop", "pole")} - {None}
    out = []
    for i in o.attrs.get("near_ids", []):
        n = city.object(i)
        if n.cls in CONTEXT_SKIP or n.id in own or n.attrs.get("shop") == o.id or n.attrs.get("signboard") == o.id:
            continue
        out.append(n)
    return out


def context_key(n) -> tuple:
    """What a context phrase says about a neighbour (so equal keys read the same)."""
    if n.cls in ("shop", "signboard", "billboard", "poster", "sign") or (n.cls == "building" and n.name):
        return (n.cls, n.name)
    if n.cls in ("parking lot", "lawn", "bus station"):
        return (n.cls,)
    return (n.cls, n.color)


def distinguishing_context(city, o, twins: list[int]) -> Optional[object]:
    """The nearest neighbour of `o` whose description no look-alike of `o` also has nearby."""
    taken = set()
    for t in twins:
        taken |= {context_key(n) for n in _context_objects(city, city.object(t))}
    for n in _context_objects(city, o):
        if context_key(n) not in taken:
            return n
    return None


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def noun(n) -> str:
    """A short phrase naming a context object ("the parking lot", "Family Mart", "a red car")."""
    if n.cls == "shop":
        return n.name
    if n.cls in ("billboard", "poster"):
        return f"the {n.name.title()} {n.cls}" if n.name else f"the {n.cls}"
    if n.cls in ("sign", "signboard"):
        return f"the {n.color + ' ' if n.color else ''}{n.cls} reading {n.name}" if n.name else f"the {n.cls}"
    if n.cls == "building":
        if n.name:
            return f"the {n.name}"
        return f"the {n.color} {n.attrs.get('floors', '')}-storey building".replace(" -storey", "")
    if n.cls in ("parking lot", "lawn", "bus station"):
        return f"the {n.cls}"
    if n.cls in VEHICLES:
        col = n.color or ""
        return f"{_article(col or n.cls)} {col + ' ' if col else ''}{n.cls}"
    return f"the {n.color + ' ' if n.color else ''}{n.cls}"


def relation(o, n) -> str:
    if o.cls in VEHICLES and n.cls == "parking lot":
        return "parked in"
    if o.cls in VEHICLES:
        return "parked next to"
    if n.cls == "building" and o.cls in ("shop", "sign", "signboard", "poster", "billboard"):
        return "on"
    if n.cls in ("lawn", "parking lot"):
        return "beside"
    return "next to"


def subject(o) -> str:
    """The target itself, as the published texts name it."""
    c = o.color or ""
    a = o.attrs
    if o.cls == "shop":
        kind = a.get("shop_type", "shop")
        return f"{_article(kind).capitalize()} {kind} named {o.name}" + (f" with {_article(c)} {c} signboard" if c else "")
    if o.cls == "signboard":
        return f"{_article(c or 'sign').capitalize()} {c + ' ' if c else ''}signboard with the words {o.name.upper()}"
    if o.cls == "sign":
        where = " perpendicular to the building" if a.get("orientation") == "perpendicular" else ""
        return f"{_article(c or 'sign').capitalize()} {c + ' ' if c else ''}sign with the word {o.name} on it{where}"
    if o.cls == "billboard":
        mount = {"standalone": " standing alone on the street", "pole": " on poles", "roof": " on a rooftop",
                 "wall": " on the side wall of a building"}.get(a.get("mount", ""), "")
        return f"A billboard advertising {o.name}{mount}"
    if o.cls == "poster":
        mount = {"wall": " posted on a wall", "pole": " on a street lamp pole", "standalone": " on a stand"}
        return f"A poster about {o.name.lower()}{mount.get(a.get('mount', ''), '')}"
    if o.cls == "building":
        if o.name:
            return f"The {o.name}, {_article(c or 'b')} {c + ' ' if c else ''}building with {a.get('floors', 'several')} floors"
        return f"{_article(c or 'b').capitalize()} {c + ' ' if c else ''}building with {a.get('floors', 'several')} floors"
    if o.cls == "police car":
        return "A police car"
    if o.cls == "truck":
        cargo = a.get("cargo_color")
        return f"{_article(c or 't').capitalize()} {c + ' ' if c else ''}{'and ' + cargo + ' ' if cargo else ''}pickup truck"
    return f"{_article(c or o.cls).capitalize()} {c + ' ' if c else ''}{o.cls}"


def describe(city, o, difficulty: str, twins: list[int], rng: np.random.Generator) -> str:
    """The task text: the target's look, plus a context phrase (always for hard tasks)."""
    text = subject(o)
    ctx = distinguishing_context(city, o, twins) if difficulty == "hard" else None
    if ctx is None and difficulty != "hard":
        near = _context_objects(city, o)
        if near and rng.random() < 0.6:
            ctx = near[int(rng.integers(min(3, len(near))))]
    if ctx is not None:
        text += f" {relation(o, ctx)} {noun(ctx)}"
    return text
