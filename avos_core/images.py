"""Image files: read by content (CityAVOS ships JPEGs named .png), write PNG."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from avos_core.errors import AvosError

_MAGIC = {b"\x89PNG": "png", b"\xff\xd8\xff": "jpeg", b"GIF8": "gif", b"BM": "bmp", b"RIFF": "webp"}


def sniff_format(path: str | Path) -> str | None:
    """The image format from the file's first bytes ("png", "jpeg", ...), None if unknown."""
    with open(path, "rb") as f:
        head = f.read(8)
    for magic, name in _MAGIC.items():
        if head.startswith(magic):
            return name
    return None


def read_rgb(path: str | Path) -> np.ndarray:
    """RGB uint8 HxWx3 from any format OpenCV decodes."""
    p = Path(path)
    if not p.is_file():
        raise AvosError(f"image file not found: {p}")
    data = np.frombuffer(p.read_bytes(), np.uint8)
    bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if bgr is None:
        raise AvosError(f"cannot decode image {p} (content looks like {sniff_format(p) or 'unknown'})")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    img = rgb if rgb.ndim == 2 else cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    if not cv2.imwrite(str(path), img):
        raise AvosError(f"cannot write image {path}")
