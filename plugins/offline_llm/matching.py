"""How much an image region looks like the target image, by OpenCV: hue-saturation histograms, the
target cut out of its image with GrabCut, ORB descriptor matches, and the colours a text names.

`ImageMatcher` owns the state this needs: one ORB detector, the target features keyed by the
target image's content (GrabCut draws from OpenCV's RNG seeded per call, so features are a
function of the pixels alone) and the scores of the regions it saw lately, keyed by their pixels
(a step's queries score the same regions again, each with its own candidate objects). It is not
thread-safe; `OfflineLLM` serialises its callers.
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict
from typing import Any, Optional

import cv2
import numpy as np

from avos_plugins.offline_llm import commonsense as CS
from avos_plugins.offline_llm.text import text_colours


def hist(rgb: np.ndarray, mask: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """Hue x saturation histogram (30 x 4 bins): brightness-free, so sun and shade compare alike."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
    m = None if mask is None else mask.astype(np.uint8) * 255
    if m is not None and int(m.sum()) == 0:
        return None
    h = cv2.calcHist([hsv], [0, 1], m, [30, 4], [0, 180, 0, 256]).ravel()
    s = h.sum()
    return h / s if s > 0 else None


def _colour_names(H: np.ndarray, S: np.ndarray, V: np.ndarray) -> np.ndarray:
    """`commonsense.COLOUR_NAMES` index of each (H, S, V) by plain HSV rules (arrays broadcast)."""
    names = CS.COLOUR_NAMES
    out = np.full(np.broadcast_shapes(H.shape, S.shape, V.shape), names.index("grey"), np.uint8)
    achro = (S < 45) | ((S < 70) & (V > 200))
    out[np.broadcast_to(achro & (V >= 185), out.shape)] = names.index("white")
    chrom = ~achro & (V >= 55)
    for (lo, hi), name in CS.HUE_BANDS:
        out[chrom & (H >= lo) & (H < hi)] = names.index(name)
    out[chrom & (H >= 5) & (H < 25) & (V < 150)] = names.index("brown")
    out[chrom & (H >= 10) & (H < 30) & (S < 100) & (V >= 170)] = names.index("beige")
    out[np.broadcast_to(V < 55, out.shape)] = names.index("black")
    return out


_NAME_LUT: Optional[np.ndarray] = None


def colour_name_lut() -> np.ndarray:
    """`_colour_names` of every 8-bit OpenCV HSV value, flat at (H * 256 + S) * 256 + V: the rules run
    once per process (~0.3 s) instead of a dozen passes over every region's pixels."""
    global _NAME_LUT
    if _NAME_LUT is None:
        H, S, V = (np.arange(n, dtype=np.int16).reshape(sh) for n, sh in ((180, (-1, 1, 1)), (256, (1, -1, 1)), (256, (1, 1, -1))))
        _NAME_LUT = _colour_names(H, S, V).reshape(-1)
    return _NAME_LUT


def colour_shares(rgb: np.ndarray, mask: Optional[np.ndarray]) -> Optional[np.ndarray]:
    """Share of the region's pixels per `commonsense.COLOUR_NAMES` entry, by plain HSV rules."""
    hsv = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2HSV)
    # packed over the whole crop, then masked (a boolean index into a 3-channel image is slow), and
    # only the region's pixels looked up: the table's 12 MB are gathered from at random
    flat = (hsv[..., 0].astype(np.int32) << 16) | (hsv[..., 1].astype(np.int32) << 8) | hsv[..., 2]
    names = np.take(colour_name_lut(), flat[mask] if mask is not None else flat.reshape(-1))
    if len(names) == 0:
        return None
    return np.bincount(names, minlength=len(CS.COLOUR_NAMES)) / len(names)


class ImageMatcher:
    """Appearance similarity of image regions to a target image (see `appearance`)."""

    TARGET_CACHE = 4  # target images whose features are kept (the task's image and a resized copy of it)
    SCORE_CACHE = 1024  # region scores kept: a score is a pure function of the region's pixels, mask and text

    def __init__(self, cfg):
        self.cfg = cfg
        self._orb = cv2.ORB_create(nfeatures=300)
        self._target_cache: dict[bytes, Any] = {}
        self._last_image: Optional[tuple] = None  # (array, content key): the array is held, so `is` stays valid
        self._scores: OrderedDict[bytes, float] = OrderedDict()

    def text_colour_agreement(self, text: str, rgb: np.ndarray, mask: Optional[np.ndarray]) -> Optional[float]:
        """How well a region shows the colours the text names (mean over them), None when it names none."""
        groups = text_colours(text)
        if not groups:
            return None
        shares = colour_shares(rgb, mask)
        if shares is None:
            return 0.0
        need = self.cfg.text_colour_share
        return float(np.mean([min(1.0, sum(shares[CS.COLOUR_NAMES.index(n)] for n in g) / need) for g in groups]))

    def orb_desc(self, rgb: np.ndarray, mask: Optional[np.ndarray]):
        """ORB descriptors of a region, upscaled so its short side has at least 160 pixels."""
        gray = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        scale = 160.0 / max(1, min(gray.shape))
        if scale > 1.0:
            gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
            if mask is not None:
                mask = cv2.resize(mask.astype(np.uint8), (gray.shape[1], gray.shape[0]), interpolation=cv2.INTER_NEAREST)
        m = None if mask is None else mask.astype(np.uint8) * 255
        _, desc = self._orb.detectAndCompute(gray, m)
        return desc

    def target_features(self, target_image: np.ndarray):
        """Colour histogram and ORB descriptors of the target, cut out of its image with GrabCut.

        Target images are close-ups with the target in the middle and context around it, so
        GrabCut initialised with the central rectangle separates the target from the street;
        when it keeps almost nothing the central crop stands in. Keyed by the image's content, and
        GrabCut's k-means draws from OpenCV's RNG seeded here, so the features are a function of the
        pixels alone, never of what ran earlier in the process.
        """
        key = self._target_key(target_image)
        hit = self._target_cache.get(key)
        if hit is not None:
            return hit
        h, w = target_image.shape[:2]
        f = self.cfg.target_crop
        x0, y0 = int(w * (1 - f) / 2), int(h * (1 - f) / 2)
        x1, y1 = max(x0 + 1, w - x0), max(y0 + 1, h - y0)
        mask = np.zeros((h, w), bool)
        mask[y0:y1, x0:x1] = True
        sw, sh = 160, max(8, round(160 * h / max(1, w)))
        if w >= 16 and h >= 16:
            small = cv2.resize(np.ascontiguousarray(target_image), (sw, sh), interpolation=cv2.INTER_AREA)
            gc = np.zeros((sh, sw), np.uint8)
            rect = (int(sw * (1 - f) / 2), int(sh * (1 - f) / 2), max(2, int(sw * f)), max(2, int(sh * f)))
            try:
                cv2.setRNGSeed(self.cfg.seed)
                cv2.grabCut(cv2.cvtColor(small, cv2.COLOR_RGB2BGR), gc, rect, np.zeros((1, 65)), np.zeros((1, 65)), 4,
                            cv2.GC_INIT_WITH_RECT)
                fg = cv2.resize(((gc == 1) | (gc == 3)).astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST) > 0
                if fg.sum() >= 0.002 * h * w:
                    mask = fg
            except cv2.error:
                pass
        ys, xs = np.nonzero(mask)
        crop = (slice(ys.min(), ys.max() + 1), slice(xs.min(), xs.max() + 1))
        feats = (hist(target_image, mask), self.orb_desc(target_image[crop], mask[crop]))
        # a few entries: one agent may ask about the task's image and a resized copy of it in turn
        if len(self._target_cache) >= self.TARGET_CACHE:
            self._target_cache.pop(next(iter(self._target_cache)))
        self._target_cache[key] = feats
        return feats

    def _target_key(self, target_image: np.ndarray) -> bytes:
        last = self._last_image
        if last is not None and last[0] is target_image:  # hashing every call would cost ~1 ms a candidate
            return last[1]
        img = np.ascontiguousarray(target_image)
        key = hashlib.sha1(img.tobytes()).digest() + repr(img.shape).encode()
        self._last_image = (target_image, key)
        return key

    def appearance(self, target_image: np.ndarray, image: np.ndarray, box: Any = None, mask: Any = None,
                   text: str = "") -> float:
        """Hue-saturation histogram intersection with the target's pixels, blended with the ORB match
        rate (`local_weight`) and, when `text` names the target's colours, with how well the region
        shows them (`text_colour_weight`)."""
        if box is not None:
            x0, y0, x1, y1 = (int(round(v)) for v in box)
            x0, y0 = max(0, x0), max(0, y0)
            x1, y1 = min(image.shape[1], max(x1, x0 + 1)), min(image.shape[0], max(y1, y0 + 1))
            image = image[y0:y1, x0:x1]
            mask = None if mask is None else np.asarray(mask)[y0:y1, x0:x1]
        h = hashlib.sha1(np.ascontiguousarray(image).tobytes())
        if mask is not None:
            h.update(np.ascontiguousarray(mask).tobytes())
        key = b"".join((self._target_key(target_image), h.digest(), repr((image.shape, image.dtype.str, None if mask is None
                        else (mask.shape, mask.dtype.str))).encode(), text.encode()))
        hit = self._scores.get(key)
        if hit is not None:
            self._scores.move_to_end(key)
            return hit
        score = self._appearance(target_image, image, mask, text)
        self._scores[key] = score
        if len(self._scores) > self.SCORE_CACHE:
            self._scores.popitem(last=False)
        return score

    def _appearance(self, target_image: np.ndarray, image: np.ndarray, mask: Optional[np.ndarray], text: str) -> float:
        t_hist, t_desc = self.target_features(target_image)
        c_hist = hist(image, mask)
        if t_hist is None or c_hist is None:
            return 0.0
        score = float(np.minimum(t_hist, c_hist).sum())
        wl = self.cfg.local_weight
        if wl > 0:
            c_desc = self.orb_desc(image, mask)
            local = 0.0
            if t_desc is not None and c_desc is not None and len(t_desc) >= 8 and len(c_desc) >= 8:
                pairs = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(c_desc, t_desc, k=2)
                local = min(1.0, sum(1 for p in pairs if len(p) == 2 and p[0].distance < 0.75 * p[1].distance) / 20.0)
            score = (1 - wl) * score + wl * local
        agree = self.text_colour_agreement(text, image, mask) if text else None
        if agree is not None:
            wt = self.cfg.text_colour_weight
            score = (1 - wt) * score + wt * agree
        return score
