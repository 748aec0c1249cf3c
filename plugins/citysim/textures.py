"""Texture images drawn with OpenCV and packed into one atlas (RGB uint8).

Every surface of the city samples this atlas through its hit's texture coordinates, so text
(shop names, signs, poster slogans) is real pixels: legible when the UAV is close, a blur of
colour when it is far. Drawing works in RGB; OpenCV's colour arguments are given as RGB too.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

FONT = cv2.FONT_HERSHEY_DUPLEX
FONT_BOLD = cv2.FONT_HERSHEY_TRIPLEX

COLORS: dict[str, tuple[int, int, int]] = {
    "white": (236, 236, 232), "black": (30, 30, 34), "red": (196, 32, 36), "blue": (36, 78, 190),
    "silver": (176, 180, 186), "grey": (120, 122, 126), "yellow": (236, 196, 30), "pink": (232, 120, 170),
    "green": (40, 150, 70), "orange": (236, 120, 30), "purple": (120, 60, 160), "brown": (120, 80, 50),
    "dark green": (40, 82, 48), "light blue": (120, 180, 230), "beige": (220, 204, 170), "cyan": (40, 180, 200),
}


@dataclass(frozen=True)
class Tex:
    """A rectangle of the atlas: origin and size in atlas pixels."""

    x: int
    y: int
    w: int
    h: int


class Atlas:
    """Shelf-packed texture atlas; `finish()` crops it to the rows in use."""

    def __init__(self, width: int = 4096, max_height: int = 8192):
        self.width = width
        self.image = np.zeros((max_height, width, 3), np.uint8)
        self.top = 0  # first row no shelf uses yet
        self.shelves: dict[int, list[int]] = {}  # height bucket -> [shelf y, cursor x]
        self._solid: dict[tuple[int, int, int], Tex] = {}

    def add(self, img: np.ndarray, repeat: bool = False) -> Tex:
        """Place `img`; a tile meant to repeat is resized to power-of-two sides, so the renderer
        wraps texture coordinates with a bit mask instead of a float modulo. Images share a
        shelf with others of the same power-of-two height class, which keeps the atlas dense."""
        if repeat:
            h, w = img.shape[:2]
            img = cv2.resize(img, (pow2(w), pow2(h)), interpolation=cv2.INTER_NEAREST)
        h, w = img.shape[:2]
        if w > self.width:
            raise ValueError(f"texture {w} px wider than the atlas ({self.width})")
        bucket = pow2(h)
        shelf = self.shelves.get(bucket)
        if shelf is None or shelf[1] + w > self.width:
            if self.top + bucket > self.image.shape[0]:
                raise ValueError("texture atlas full")
            shelf = self.shelves[bucket] = [self.top, 0]
            self.top += bucket
        x, y = shelf[1], shelf[0]
        self.image[y:y + h, x:x + w] = img
        shelf[1] += w
        return Tex(x, y, w, h)

    def solid(self, rgb: tuple[int, int, int]) -> Tex:
        key = tuple(int(c) for c in rgb)
        if key not in self._solid:
            self._solid[key] = self.add(np.full((2, 2, 3), key, np.uint8))
        return self._solid[key]

    def finish(self) -> np.ndarray:
        return np.ascontiguousarray(self.image[:max(self.top, 1)])


def pow2(n: int) -> int:
    return 1 << max(0, int(n - 1).bit_length())


def color(name_or_rgb) -> tuple[int, int, int]:
    return COLORS[name_or_rgb] if isinstance(name_or_rgb, str) else tuple(int(c) for c in name_or_rgb)


def _scale(rgb, f: float) -> tuple[int, int, int]:
    return tuple(int(np.clip(c * f, 0, 255)) for c in rgb)


def _noise(rng: np.random.Generator, h: int, w: int, base, amp: float) -> np.ndarray:
    n = rng.normal(0.0, amp, (h, w, 1))
    return np.clip(np.asarray(base, float)[None, None, :] + n, 0, 255).astype(np.uint8)


def fit_text(img: np.ndarray, text: str, box: tuple[int, int, int, int], rgb, font=FONT, thick_frac=0.09) -> None:
    """Draw `text` as large as fits in box = (x0, y0, x1, y1), centred."""
    x0, y0, x1, y1 = box
    bw, bh = x1 - x0, y1 - y0
    (tw, th), base = cv2.getTextSize(text, font, 1.0, 1)
    scale = min(bw / max(tw, 1), bh / max(th + base, 1)) * 0.92
    thick = max(1, int(round(scale * 22 * thick_frac)))
    (tw, th), base = cv2.getTextSize(text, font, scale, thick)
    org = (x0 + (bw - tw) // 2, y0 + (bh + th) // 2 - base // 3)
    cv2.putText(img, text, org, font, scale, tuple(int(c) for c in rgb), thick, cv2.LINE_AA)


def fit_lines(img: np.ndarray, lines: list[str], box, rgb, font=FONT) -> None:
    x0, y0, x1, y1 = box
    n = len(lines)
    step = (y1 - y0) / n
    for i, line in enumerate(lines):
        fit_text(img, line, (x0, int(y0 + i * step), x1, int(y0 + (i + 1) * step)), rgb, font)


def vertical_text(img: np.ndarray, text: str, box, rgb, font=FONT) -> None:
    """Letters stacked top to bottom (blade signs perpendicular to a facade)."""
    chars = [c for c in text.upper() if c != " "][:8] or ["?"]
    x0, y0, x1, y1 = box
    step = (y1 - y0) / len(chars)
    for i, c in enumerate(chars):
        fit_text(img, c, (x0, int(y0 + i * step), x1, int(y0 + (i + 1) * step)), rgb, font)


# --- surfaces -----------------------------------------------------------------------------

def asphalt(rng, w: int, h: int) -> np.ndarray:
    return _noise(rng, h, w, (74, 76, 80), 5.0)


def road_tile(rng, width_m: float, px_per_m: float = 8.0, length_m: float = 8.0) -> np.ndarray:
    """One repeat of a two-lane road across its width: edge lines and a dashed centre line."""
    w, h = int(width_m * px_per_m), int(length_m * px_per_m)
    img = asphalt(rng, w, h)
    e = int(0.5 * px_per_m)
    lw = max(2, int(0.18 * px_per_m))
    img[:, e:e + lw] = (225, 225, 220)
    img[:, w - e - lw:w - e] = (225, 225, 220)
    c = w // 2
    img[: h // 2, c - lw // 2 - 1:c + lw // 2 + 1] = (240, 200, 40)
    return img


def crossing_tile(rng, px_per_m: float = 8.0) -> np.ndarray:
    """A zebra crossing repeat (1 m of stripe + gap across the road)."""
    s = int(px_per_m)
    img = asphalt(rng, s, 3 * s)
    img[:, : s // 2] = (230, 230, 226)
    return img


def paving(rng, base=(176, 170, 160), px_per_m: float = 8.0, tile_m: float = 2.0) -> np.ndarray:
    n = int(px_per_m * tile_m)
    img = _noise(rng, n, n, base, 4.0)
    img[0, :] = _scale(base, 0.8)
    img[:, 0] = _scale(base, 0.8)
    img[n // 2, :] = _scale(base, 0.88)
    img[:, n // 2] = _scale(base, 0.88)
    return img


def grass(rng, px: int = 32) -> np.ndarray:
    img = _noise(rng, px, px, (78, 142, 58), 12.0)
    spots = rng.integers(0, px, (10, 2))
    for x, y in spots:
        cv2.circle(img, (int(x), int(y)), 1, (60, 120, 44), -1)
    return img


def parking_bay(rng, bay_w: float = 2.5, bay_d: float = 5.0, px_per_m: float = 10.0) -> np.ndarray:
    """One bay seen from above: asphalt with a white line on its left and at its back."""
    w, h = int(bay_w * px_per_m), int(bay_d * px_per_m)
    img = _noise(rng, h, w, (92, 94, 98), 4.0)
    lw = max(2, int(0.15 * px_per_m))
    img[:, :lw] = (235, 235, 230)
    img[:lw, :] = (235, 235, 230)
    return img


def roof(rng, base=(132, 130, 128)) -> np.ndarray:
    img = _noise(rng, 32, 32, base, 6.0)
    img[::16, :] = _scale(base, 0.85)
    return img


def leaves(rng, base=(56, 110, 46)) -> np.ndarray:
    img = _noise(rng, 16, 16, base, 14.0)
    for x, y in rng.integers(0, 16, (8, 2)):
        img[y, x] = _scale(base, 1.35)
    return img


def bark(rng) -> np.ndarray:
    return _noise(rng, 4, 8, (96, 70, 48), 8.0)


# --- buildings ----------------------------------------------------------------------------

def facade_tile(rng, wall, glass, px_per_m: float = 10.0, bay_m: float = 3.0, floor_m: float = 3.5,
                kind: int = 0) -> np.ndarray:
    """One bay x one floor of an upper facade: wall, a window with a frame and a sill."""
    w, h = int(bay_m * px_per_m), int(floor_m * px_per_m)
    img = _noise(rng, h, w, wall, 3.0)
    if kind == 0:      # punched windows
        x0, x1, y0, y1 = int(0.2 * w), int(0.8 * w), int(0.25 * h), int(0.8 * h)
    elif kind == 1:    # ribbon windows
        x0, x1, y0, y1 = 0, w, int(0.3 * h), int(0.78 * h)
    else:              # tall windows
        x0, x1, y0, y1 = int(0.3 * w), int(0.7 * w), int(0.12 * h), int(0.9 * h)
    g = np.asarray(glass, float)
    grad = np.linspace(1.15, 0.8, max(y1 - y0, 1))[:, None, None]
    img[y0:y1, x0:x1] = np.clip(g[None, None, :] * grad, 0, 255).astype(np.uint8)
    frame = _scale(wall, 0.7)
    cv2.rectangle(img, (x0, y0), (x1 - 1, y1 - 1), frame, 1)
    if kind != 1:
        cv2.line(img, ((x0 + x1) // 2, y0), ((x0 + x1) // 2, y1 - 1), frame, 1)
    img[y1:y1 + 1, max(x0 - 1, 0):x1 + 1] = _scale(wall, 1.15)
    return img


def ground_wall_tile(rng, wall, px_per_m: float = 10.0, bay_m: float = 3.0, height_m: float = 4.5) -> np.ndarray:
    """Ground floor without a shop: plinth, a small window, a band under the first floor."""
    w, h = int(bay_m * px_per_m), int(height_m * px_per_m)
    img = _noise(rng, h, w, _scale(wall, 0.92), 3.0)
    img[h - int(0.6 * px_per_m):, :] = _scale(wall, 0.6)
    img[: int(0.35 * px_per_m), :] = _scale(wall, 0.8)
    cv2.rectangle(img, (int(0.3 * w), int(0.3 * h)), (int(0.7 * w), int(0.62 * h)), (70, 84, 96), -1)
    return img


def storefront(rng, width_m: float, height_m: float, trim, px_per_m: float = 24.0) -> np.ndarray:
    """A shop's glass front: display windows, a door, goods shapes behind the glass."""
    w, h = max(8, int(width_m * px_per_m)), max(8, int(height_m * px_per_m))
    img = np.empty((h, w, 3), np.uint8)
    img[:] = trim
    m = int(0.15 * px_per_m)
    glass = np.array([96, 122, 136], float)
    grad = np.linspace(1.2, 0.75, h - 2 * m)[:, None, None]
    img[m:h - m, m:w - m] = np.clip(glass[None, None] * grad, 0, 255).astype(np.uint8)
    # goods on shelves
    for _ in range(int(width_m * 3)):
        x = int(rng.integers(m, max(m + 1, w - m - 6)))
        y = int(rng.integers(int(0.45 * h), h - m - 4))
        cv2.rectangle(img, (x, y), (x + int(rng.integers(3, 8)), y + int(rng.integers(3, 10))),
                      tuple(int(c) for c in rng.integers(60, 240, 3)), -1)
    dw = int(1.2 * px_per_m)
    dx = w // 2 - dw // 2
    cv2.rectangle(img, (dx, int(0.25 * h)), (dx + dw, h - m), _scale(trim, 0.7), 2)
    cv2.line(img, (w // 2, int(0.25 * h)), (w // 2, h - m), _scale(trim, 0.7), 1)
    for x in range(m, w - m, int(2.0 * px_per_m)):
        cv2.line(img, (x, m), (x, h - m), trim, 2)
    return img


def signboard(name: str, bg, fg, width_m: float, height_m: float, px_per_m: float = 64.0,
              logo: bool = True) -> np.ndarray:
    """A shop's name board: the name in large letters, a coloured logo square, a border."""
    w = int(min(width_m * px_per_m, 1024))
    h = int(min(height_m * px_per_m, w * height_m / width_m))
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bg
    b = max(2, h // 14)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), _scale(bg, 0.6), b)
    x0 = b * 2
    if logo and w > 3 * h:
        s = int(h * 0.62)
        y = (h - s) // 2
        cv2.rectangle(img, (x0, y), (x0 + s, y + s), fg, -1)
        cv2.circle(img, (x0 + s // 2, y + s // 2), s // 3, bg, -1)
        x0 += s + b * 2
    fit_text(img, name, (x0, b * 2, w - b * 2, h - b * 2), fg, FONT_BOLD)
    return img


def blade_sign(text: str, bg, fg, width_m: float, height_m: float, px_per_m: float = 48.0) -> np.ndarray:
    w, h = int(width_m * px_per_m), int(height_m * px_per_m)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bg
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), _scale(bg, 0.55), max(2, w // 14))
    vertical_text(img, text, (w // 8, h // 24, w - w // 8, h - h // 24), fg, FONT_BOLD)
    return img


def text_sign(lines: list[str], bg, fg, width_m: float, height_m: float, px_per_m: float = 64.0,
              symbol: str = "") -> np.ndarray:
    """A flat information sign (PARKING, BUS, EXIT ...), optionally with a big symbol letter."""
    w, h = int(width_m * px_per_m), int(height_m * px_per_m)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bg
    b = max(2, min(w, h) // 16)
    cv2.rectangle(img, (b, b), (w - b - 1, h - b - 1), fg, max(1, b // 2))
    if symbol:
        fit_text(img, symbol, (b * 2, b * 2, w - b * 2, int(h * 0.68)), fg, FONT_BOLD)
        fit_lines(img, lines, (b * 2, int(h * 0.68), w - b * 2, h - b * 2), fg)
    else:
        fit_lines(img, lines, (b * 2, b * 2, w - b * 2, h - b * 2), fg, FONT_BOLD)
    return img


def poster_art(rng, title: str, subtitle: str, width_m: float, height_m: float, px_per_m: float = 48.0) -> np.ndarray:
    """Poster / billboard art: a gradient, a few bold shapes, a title and a subtitle line."""
    w, h = int(min(width_m * px_per_m, 1024)), int(min(height_m * px_per_m, 768))
    c1 = rng.integers(30, 230, 3).astype(float)
    c2 = rng.integers(30, 230, 3).astype(float)
    t = np.linspace(0, 1, h)[:, None, None]
    img = np.clip(c1 * (1 - t) + c2 * t, 0, 255).astype(np.uint8).repeat(w, axis=1)
    for _ in range(int(rng.integers(2, 5))):
        col = tuple(int(c) for c in rng.integers(0, 256, 3))
        cx, cy = int(rng.integers(0, w)), int(rng.integers(int(0.3 * h), h))
        r = int(rng.integers(min(w, h) // 8, min(w, h) // 3))
        if rng.random() < 0.5:
            cv2.circle(img, (cx, cy), r, col, -1, cv2.LINE_AA)
        else:
            cv2.rectangle(img, (cx - r, cy - r // 2), (cx + r, cy + r // 2), col, -1)
    light = float(np.mean(c1)) < 128
    fg = (250, 250, 245) if light else (20, 20, 24)
    band = int(0.36 * h)
    cv2.rectangle(img, (0, 0), (w, band), tuple(int(c) for c in _scale(c1, 0.7)), -1)
    fit_text(img, title, (w // 20, h // 30, w - w // 20, band - h // 30), fg, FONT_BOLD)
    if subtitle:
        fit_text(img, subtitle, (w // 10, int(0.82 * h), w - w // 10, h - h // 30), (250, 250, 245), FONT)
    cv2.rectangle(img, (0, 0), (w - 1, h - 1), (240, 240, 240), max(2, w // 80))
    return img


# --- vehicles and facilities -----------------------------------------------------------------

def car_side(rng, paint, px_per_m: float = 20.0, length_m: float = 4.4, height_m: float = 0.8,
             band=None, text: str = "") -> np.ndarray:
    w, h = int(length_m * px_per_m), int(height_m * px_per_m)
    img = _noise(rng, h, w, paint, 2.0)
    if band is not None:
        img[int(0.35 * h):int(0.7 * h)] = band
    if text:
        fit_text(img, text, (int(0.25 * w), int(0.3 * h), int(0.75 * w), int(0.75 * h)), (250, 250, 250), FONT_BOLD)
    cv2.line(img, (int(0.5 * w), 0), (int(0.5 * w), h), _scale(paint, 0.6), 1)
    return img


def car_glass(rng, paint, px_per_m: float = 20.0, length_m: float = 2.4, height_m: float = 0.6) -> np.ndarray:
    w, h = int(length_m * px_per_m), int(height_m * px_per_m)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = paint
    m = max(1, h // 6)
    img[m:h - 1, m:w - m] = (40, 52, 62)
    img[m:h - 1, w // 2 - 1:w // 2 + 1] = paint
    return img


def car_roof(rng, paint, text: str = "", px_per_m: float = 20.0, length_m: float = 2.4, width_m: float = 1.6) -> np.ndarray:
    w, h = int(length_m * px_per_m), int(width_m * px_per_m)
    img = _noise(rng, h, w, paint, 2.0)
    if text:
        fit_text(img, text, (2, 2, w - 2, h - 2), (30, 40, 120), FONT_BOLD)
    return img


def vending_front(rng, body, px_per_m: float = 40.0) -> np.ndarray:
    w, h = int(1.0 * px_per_m), int(1.9 * px_per_m)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = body
    cv2.rectangle(img, (3, 4), (int(0.7 * w), int(0.62 * h)), (200, 215, 225), -1)
    rows = 4
    for r in range(rows):
        y = 6 + r * int(0.14 * h)
        for c in range(5):
            x = 5 + c * int(0.12 * w)
            cv2.rectangle(img, (x, y), (x + 3, y + int(0.09 * h)), tuple(int(v) for v in rng.integers(40, 250, 3)), -1)
    cv2.rectangle(img, (int(0.76 * w), int(0.2 * h)), (w - 4, int(0.4 * h)), (40, 40, 40), -1)
    cv2.rectangle(img, (6, int(0.74 * h)), (int(0.7 * w), int(0.84 * h)), (25, 25, 25), -1)
    fit_text(img, "DRINKS", (4, int(0.64 * h), int(0.7 * w), int(0.73 * h)), (250, 250, 250))
    return img


def shelter_panel(rng, title: str, px_per_m: float = 32.0, width_m: float = 5.6, height_m: float = 2.2) -> np.ndarray:
    """The back wall of a bus shelter: glass, the route board and an advert."""
    w, h = int(width_m * px_per_m), int(height_m * px_per_m)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = (150, 178, 190)
    ad = poster_art(rng, title, "", 1.2, 1.8, px_per_m)
    ah, aw = min(ad.shape[0], h - 8), min(ad.shape[1], w // 3)
    img[4:4 + ah, w - aw - 6:w - 6] = ad[:ah, :aw]
    cv2.rectangle(img, (6, 6), (int(0.4 * w), int(0.35 * h)), (30, 70, 150), -1)
    fit_text(img, "BUS", (8, 8, int(0.4 * w) - 2, int(0.35 * h) - 2), (250, 250, 250), FONT_BOLD)
    return img


def bins_front(rng, colors: list, px_per_m: float = 32.0, width_m: float = 3.6, height_m: float = 1.2) -> np.ndarray:
    w, h = int(width_m * px_per_m), int(height_m * px_per_m)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = (70, 70, 70)
    n = len(colors)
    bw = w // n
    for i, c in enumerate(colors):
        cv2.rectangle(img, (i * bw + 3, 4), ((i + 1) * bw - 3, h - 1), c, -1)
        cv2.rectangle(img, (i * bw + 3, 4), ((i + 1) * bw - 3, 10), _scale(c, 0.7), -1)
    return img


def cabinet_front(rng, body, px_per_m: float = 40.0, width_m: float = 1.2, height_m: float = 1.4) -> np.ndarray:
    w, h = int(width_m * px_per_m), int(height_m * px_per_m)
    img = _noise(rng, h, w, body, 2.0)
    cv2.rectangle(img, (3, 3), (w // 2 - 2, h - 4), _scale(body, 0.75), 1)
    cv2.rectangle(img, (w // 2 + 1, 3), (w - 4, h - 4), _scale(body, 0.75), 1)
    cv2.circle(img, (w // 2 - 6, h // 2), 2, (40, 40, 40), -1)
    cv2.rectangle(img, (w // 2 + 8, 8), (w - 10, 18), (230, 190, 30), -1)
    return img
