"""The `gt` segmenter: Grounded-SAM's interface over the simulator's segmentation channel.

It is privileged (``privileged = True``): the runner hands it the simulator's ground-truth
frame (`Simulator.privileged_frame()`: instance ids permuted per episode, class ids) through
`observe_privileged` before each step; no agent stage ever sees that frame. What it returns is
what Grounded-SAM returns: masks, boxes, the prompt as label, scores; no simulator id. The masks
come as one index image (`Detections.index`), since instances never overlap. Every
episode record of a run with it says ``privileged_perception: true``.

It keeps the instances whose class a text prompt names and returns them labelled with that
prompt, through a noise model in which detection gets worse with distance:

- an instance is missed with probability p_miss(d) (and always when smaller than
  `min_pixels`), rising linearly from `miss_near` at `near_distance` to `miss_far` at
  `far_distance` (d = the mean depth of the instance's pixels);
- an instance is labelled as a prompted look-alike class (car <-> police car <-> jeep <-> truck,
  sign <-> signboard <-> billboard <-> poster, ...) with probability p_confuse(d), rising the
  same way from `confusion_near` to `confusion_far`; this is how an unprompted truck far away
  comes back as "car", the "similar objects are hard to tell apart from far away" challenge.

The draws are a function of (seed, pose rounded to 10 cm / 1 degree, and the instance's class,
bounding box and pixel count in the view), so a run is deterministic for a seed whatever the
episode order, the same view always gives the same detections, and nothing depends on the
instance ids: renumbering the objects (swapping the target's id with another object's, the
per-episode permutation) changes no detection. Detections come in the order of their first
pixel in the image (row-major), not of their ids.
"""
from __future__ import annotations

import hashlib
import re
import threading
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from avos_core.config import POSITIVE, InvalidConfig, check_ranges
from avos_core.errors import AvosError
from avos_core.hookspecs import hookimpl
from avos_core.interfaces import Segmenter
from avos_core.types import Detections, Observation, Segmentation


def _default_groups() -> dict[str, list[str]]:
    return {
        "vehicle": ["car", "police car", "truck", "jeep"],
        "facility": ["bus station", "garbage station", "vending machine", "fire hydrant", "bench", "pavilion",
                     "railing", "cabinet"],
        "sign": ["sign", "signboard"],
        "billboard": ["billboard", "poster"],
        "shop": ["shop", "signboard"],
        "trash": ["garbage station"], "garbage": ["garbage station"], "bin": ["garbage station"],
        "house": ["building"], "wall": ["building"], "parking": ["parking lot"], "grass": ["lawn"],
        "fence": ["railing"], "street": ["road"], "pavement": ["sidewalk"], "lamp": ["pole"],
    }


def _default_look_alikes() -> list[list[str]]:
    return [["car", "police car", "jeep", "truck"], ["sign", "signboard", "billboard", "poster"],
            ["garbage station", "cabinet", "vending machine"], ["bus station", "pavilion"]]


@dataclass
class GtConfig:
    """Options of the ground-truth segmenter and its noise model."""

    seed: int = 0  # seeds the noise (with the pose and each instance's class, box and pixel count)
    classes: list[str] = field(default_factory=list)  # vocabulary for free prompts; empty: the classes the simulator reports
    min_pixels: int = 12  # instances with fewer pixels are never detected
    near_distance: float = 15.0  # metres; below this the noise is at its near level
    far_distance: float = 100.0  # metres; beyond this the noise is at its far level
    miss_near: float = 0.02  # miss probability up close
    miss_far: float = 0.5  # miss probability at far_distance
    confusion_near: float = 0.0  # look-alike confusion probability up close
    confusion_far: float = 0.4  # look-alike confusion probability at far_distance
    groups: dict[str, list[str]] = field(default_factory=_default_groups)  # prompt word -> classes it also names
    look_alikes: list[list[str]] = field(default_factory=_default_look_alikes)  # classes confused with each other
    ignore_classes: list[str] = field(default_factory=lambda: ["ground", "sky"])  # never detected

    def validate(self) -> None:
        check_ranges(self, {
            "seed": (0, None, ">= 0"), "min_pixels": (0, None, ">= 0 (pixels)"),
            "near_distance": (0, None, ">= 0 (metres)"), "far_distance": (POSITIVE, None, "> 0 (metres)"),
            **{k: (0, 1, "0..1", "a probability") for k in ("miss_near", "miss_far", "confusion_near", "confusion_far")}})
        if self.far_distance <= self.near_distance:
            raise InvalidConfig("far_distance", self.far_distance, f"> near_distance ({self.near_distance})")


class GtSegmenter(Segmenter):
    """Prompted classes from the segmentation channel, with distance-dependent misses and confusions."""

    name = "gt"
    Config = GtConfig
    privileged = True  # reads the simulator's ground truth

    def __init__(self, cfg: GtConfig):
        super().__init__(cfg)
        self._seen: list[str] = []
        self._local = threading.local()  # the frame of this thread's episode (slots of one worker share a segmenter)
        self._alike: dict[str, set[str]] = {}
        for group in cfg.look_alikes:
            for c in group:
                self._alike.setdefault(c, set()).update(g for g in group if g != c)

    def observe_privileged(self, frame: Optional[Segmentation]) -> None:
        self._local.frame = frame

    def vocabulary(self) -> list[str]:
        vocab = list(self.cfg.classes) or list(self._seen)
        return [c for c in vocab if c not in self.cfg.ignore_classes]

    def prompt_classes(self, prompt: str, classes: Sequence[str]) -> set[str]:
        """The simulator classes a prompt names: exact, plural, group word, or a class inside the phrase."""
        p = " ".join(prompt.lower().split())
        lower = {c.lower(): c for c in classes}
        for cand in (p, p[:-1] if p.endswith("s") else p):
            if cand in lower:
                return {lower[cand]}
        if p in self.cfg.groups:
            return {lower[c] for c in map(str.lower, self.cfg.groups[p]) if c in lower}
        hits = [c for c in sorted(lower, key=len, reverse=True) if re.search(r"\b" + re.escape(c) + r"s?\b", p)]
        if hits:
            return {lower[hits[0]]}
        words = [w for w in re.findall(r"[a-z]+", p) if w in self.cfg.groups]
        return {lower[c] for w in words[-1:] for c in map(str.lower, self.cfg.groups[w]) if c in lower}

    def _ramp(self, d: np.ndarray, near: float, far: float) -> np.ndarray:
        t = np.clip((d - self.cfg.near_distance) / (self.cfg.far_distance - self.cfg.near_distance), 0.0, 1.0)
        return near + (far - near) * t

    def _uniforms(self, features: np.ndarray, obs: Observation) -> np.ndarray:
        """Three uniforms per instance, hashed from the view's key and the instance's own features
        (class, box, pixel count: one row of `features`), never from its id; an instance's draws
        do not depend on which other instances are in view."""
        p = obs.pose
        key = f"{self.cfg.seed}:{round(p.x, 1)}:{round(p.y, 1)}:{round(p.z, 1)}:{round(p.yaw)}:{round(p.pitch)}"
        h = np.full(len(features), int.from_bytes(hashlib.sha256(key.encode()).digest()[:8], "little"), np.uint64)
        f = np.ascontiguousarray(features, np.int64).view(np.uint64)
        with np.errstate(over="ignore"):
            for j in range(f.shape[1]):
                h = _mix(h ^ _mix(f[:, j] + np.uint64(0x9E3779B97F4A7C15)))
            out = [_mix(h + np.uint64((j + 1) * 0xD1B54A32D192ED03 % 2 ** 64)) >> np.uint64(11) for j in range(3)]
        return np.stack(out, axis=1).astype(np.float64) * 2.0 ** -53

    def segment(self, obs: Observation, prompts: Sequence[str]) -> Detections:
        h, w = obs.depth.shape
        seg = getattr(self._local, "frame", None)
        if seg is None:
            raise AvosError("segmenter 'gt' needs the simulator's ground-truth frame (Simulator.privileged_frame(), "
                            "handed over by the runner) and got none: this simulator has no segmentation channel "
                            "(e.g. airsim), or segment() was called outside an episode without observe_privileged()")
        if seg.instance.shape != (h, w) or (seg.pose is not None and seg.pose != obs.pose):
            raise AvosError(f"segmenter 'gt': its ground-truth frame is of another view (pose {seg.pose}, "
                            f"{seg.instance.shape[1]}x{seg.instance.shape[0]}) than the observation's (pose {obs.pose})")
        classes = list(seg.classes)
        for c in classes:
            if c not in self._seen:
                self._seen.append(c)
        prompt_of: dict[str, str] = {}
        for pr in prompts:
            for c in self.prompt_classes(pr, classes):
                prompt_of.setdefault(c, pr)
        if not prompt_of:
            return Detections.empty(h, w)
        inst2 = seg.instance
        inst = inst2.reshape(-1)
        # Run-length encode the instance image along its rows (a few thousand runs for 300 k
        # pixels): per-instance pixel counts, first pixel (hence class) and bounding box come
        # from the runs, exactly, instead of from passes over every pixel.
        starts_mask = np.empty((h, w), bool)
        starts_mask[:, 0] = True
        np.not_equal(inst2[:, 1:], inst2[:, :-1], out=starts_mask[:, 1:])
        starts = np.flatnonzero(starts_mask)
        run_len = np.diff(starts, append=h * w)
        run_id = inst[starts]
        ok = run_id >= 0
        if not ok.all():
            starts, run_len, run_id = starts[ok], run_len[ok], run_id[ok]
        if len(run_id) == 0:
            return Detections.empty(h, w)
        run_id = run_id.astype(np.int64)
        # integer run lengths summed in float64: exact (far below 2**53)
        counts_all = np.bincount(run_id, weights=run_len, minlength=1).astype(np.int64)
        ids = np.flatnonzero(counts_all)
        counts = counts_all[ids]
        # the mean depth sums the pixels one by one, in pixel order (as bincount over all valid pixels)
        depth = obs.depth.reshape(-1)  # bincount takes the weights as float64: the same values as astype
        if len(run_id) == len(ok):  # every pixel belongs to an instance
            depth_sum = np.bincount(inst, weights=depth, minlength=len(counts_all))
        else:  # pixels of no instance go to one extra bin, dropped (no compaction of the image)
            spare = len(counts_all)
            depth_sum = np.bincount(np.where(inst >= 0, inst, spare), weights=depth, minlength=spare + 1)[:spare]
        med = depth_sum[ids] / counts  # mean depth of the instance's pixels
        first = np.full(len(counts_all), -1, np.int64)
        first[run_id[::-1]] = starts[::-1]  # an instance's first pixel starts its first run
        last = np.full(len(counts_all), -1, np.int64)
        last[run_id] = starts  # and its last run is the last written
        col0 = starts % w
        x0 = np.full(len(counts_all), w, np.int64)
        np.minimum.at(x0, run_id, col0)
        x1 = np.zeros(len(counts_all), np.int64)
        np.maximum.at(x1, run_id, col0 + run_len)  # runs never cross a row end
        # nothing below may depend on the ids' values: order by first pixel (row-major), key the
        # noise by class, box and pixel count
        order = np.argsort(first[ids], kind="stable")
        ids, counts, med = ids[order], counts[order], med[order]
        sem = seg.semantic.reshape(-1)[first[ids]]
        features = np.stack([sem, x0[ids], first[ids] // w, x1[ids], last[ids] // w + 1, counts], axis=1)
        u = self._uniforms(features, obs)
        p_miss = self._ramp(med, self.cfg.miss_near, self.cfg.miss_far)
        p_conf = self._ramp(med, self.cfg.confusion_near, self.cfg.confusion_far)
        labels, keep = [], []
        for n, (iid, k) in enumerate(zip(ids, sem)):
            cls = classes[k] if 0 <= k < len(classes) else None
            if cls is None or cls in self.cfg.ignore_classes or counts[n] < self.cfg.min_pixels or u[n, 0] < p_miss[n]:
                continue
            alike = sorted(c for c in self._alike.get(cls, ()) if c in prompt_of)
            if alike and u[n, 1] < p_conf[n]:
                label = prompt_of[alike[int(u[n, 2] * len(alike)) % len(alike)]]
            elif cls in prompt_of:
                label = prompt_of[cls]
            else:
                continue
            labels.append(label)
            keep.append(n)
        if not keep:
            return Detections.empty(h, w)
        sel = ids[keep]
        n = len(sel)
        lut = np.full(len(counts_all) + 1, -1, np.int8 if n < 127 else np.int16)  # narrow: fewer bytes to compare per mask
        lut[sel + 1] = np.arange(n)
        lab = np.take(lut, inst2 + 1, mode="clip")  # pixels of no instance (id < 0) read lut[0] = -1
        # boxes from the runs: [first col, first row, last col + 1, last row + 1]
        boxes = np.stack([x0[sel], first[sel] // w, x1[sel], last[sel] // w + 1], axis=1).astype(np.float64)
        scores = np.clip(1.0 - 0.5 * p_miss[keep] - 0.3 * p_conf[keep], 0.05, 1.0)
        return Detections(None, boxes, labels, scores, index=lab)  # instances never overlap: one index image


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser over uint64 (wrapping arithmetic)."""
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return x ^ (x >> np.uint64(31))


@hookimpl
def register_segmenters(register):
    register(GtSegmenter)
