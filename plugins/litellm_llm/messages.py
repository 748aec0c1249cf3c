"""Prompt rendering and image encoding: a typed query -> chat messages, and their cache key."""
from __future__ import annotations

import base64
import hashlib
import json
import string
import threading
from pathlib import Path
from typing import Any, Sequence

import cv2
import numpy as np

from avos_core.errors import AvosError
from avos_core.queries import Query

DATA_URL = "data:image/jpeg;base64,"


def prompt_dirs(extra: str = "") -> list[Path]:
    """Where prompt templates are looked up: `extra` first, then every config dir's ``prompts/``."""
    from avos_core.cli import config_dirs

    dirs = [Path(extra).expanduser()] if extra else []
    return dirs + [d / "prompts" for d in config_dirs()]


class Templates:
    """``<kind>.txt`` templates, read once per kind (thread-safe)."""

    def __init__(self, dirs: Sequence[Path]):
        self.dirs = list(dirs)
        self._text: dict[str, tuple[Path, str]] = {}
        self._lock = threading.Lock()

    def get(self, kind: str) -> tuple[Path, str]:
        with self._lock:
            if kind not in self._text:
                for d in self.dirs:
                    p = d / f"{kind}.txt"
                    if p.is_file():
                        self._text[kind] = (p, p.read_text(encoding="utf-8"))
                        break
                else:
                    where = ", ".join(str(d) for d in self.dirs)
                    raise AvosError(f"no prompt template {kind}.txt for query kind {kind!r} in: {where}")
            return self._text[kind]

    def render(self, query: Query) -> str:
        if not query.kind:
            raise AvosError(f"query {type(query).__name__} has no `kind`, so no prompt template can be found")
        path, text = self.get(query.kind)
        variables = query.variables()
        try:
            return string.Template(text).substitute(variables).strip()
        except KeyError as exc:
            raise AvosError(f"prompt template {path} uses ${exc.args[0]}, which query kind {query.kind!r} does not "
                            f"provide; valid: {', '.join('$' + k for k in sorted(variables)) or '(none)'}") from None
        except ValueError as exc:
            raise AvosError(f"prompt template {path}: {exc} (write a literal $ as $$)") from None


def encode_jpeg(rgb: np.ndarray, max_side: int, quality: int) -> bytes:
    """RGB (or gray) uint8 -> JPEG bytes, shrunk so that its longer side is at most `max_side`."""
    img = np.asarray(rgb)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    h, w = img.shape[:2]
    if max_side > 0 and max(h, w) > max_side:
        s = max_side / max(h, w)
        img = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    bgr = img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise AvosError(f"cannot encode an image of shape {img.shape} as JPEG")
    return buf.tobytes()


def user_message(prompt: str, images: dict[str, np.ndarray], max_side: int, quality: int) -> dict[str, Any]:
    """The prompt text, then each image as a labelled base64 JPEG data URL, in the query's order."""
    parts: list[dict[str, Any]] = [{"type": "text", "text": prompt}]
    for name, rgb in images.items():
        jpeg = encode_jpeg(rgb, max_side, quality)
        parts.append({"type": "text", "text": f"[image: {name}]"})
        parts.append({"type": "image_url", "image_url": {"url": DATA_URL + base64.b64encode(jpeg).decode("ascii")}})
    return {"role": "user", "content": parts if images else prompt}


def cache_key(model: str, params: dict[str, Any], messages: list[dict[str, Any]]) -> str:
    """sha256 over the model, sampling parameters and messages, with each image replaced by its content hash."""

    def strip(m: dict[str, Any]) -> dict[str, Any]:
        c = m["content"]
        if isinstance(c, list):
            c = [{"type": "image_sha256", "sha256": hashlib.sha256(p["image_url"]["url"].encode()).hexdigest()}
                 if p.get("type") == "image_url" else p for p in c]
        return {"role": m["role"], "content": c}

    blob = json.dumps({"model": model, "params": params, "messages": [strip(m) for m in messages]},
                      sort_keys=True, ensure_ascii=False, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()
