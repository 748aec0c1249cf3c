"""What turns Grounding DINO's raw output into labelled boxes, in numpy alone (no torch): which
tokens belong to which prompt, the label and score of each box, thresholds, NMS and the cap."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class TextPass:
    """One text the detector reads: prompts joined as Grounding DINO was trained ("a. b. c.")."""

    text: str
    prompts: tuple[int, ...]  # indices into the segmenter call's prompt list
    spans: tuple[tuple[int, int], ...]  # character span of each prompt inside `text`


def text_passes(prompts: Sequence[str], n_tokens, max_tokens: int) -> list[TextPass]:
    """Split the prompts into texts the detector can read whole: `n_tokens(text)` counts a text's
    tokens with the special ones; each text stays within `max_tokens` (the model's max_text_len)
    unless one prompt alone is longer (its tail is then cut by the tokenizer)."""
    passes: list[TextPass] = []
    cur: list[int] = []

    def build(idx: list[int]) -> TextPass:
        parts, spans, pos = [], [], 0
        for i in idx:
            # a dot would split the phrase in two for the model: it reads the prompt as one phrase
            p = " ".join(prompts[i].replace(".", " ").lower().split())
            spans.append((pos, pos + len(p)))
            parts.append(p)
            pos += len(p) + 2  # ". "
        return TextPass(". ".join(parts) + ".", tuple(idx), tuple(spans))

    for i in range(len(prompts)):
        if cur and n_tokens(build(cur + [i]).text) > max_tokens:
            passes.append(build(cur))
            cur = []
        cur.append(i)
    if cur:
        passes.append(build(cur))
    return passes


def token_owners(offsets: Sequence[tuple[int, int]], spans: Sequence[tuple[int, int]]) -> np.ndarray:
    """For each token (its character offsets in the text), the index of the prompt span it lies in,
    -1 for special tokens and the separating dots."""
    out = np.full(len(offsets), -1, np.int64)
    for t, (a, b) in enumerate(offsets):
        if b <= a:
            continue
        for k, (s, e) in enumerate(spans):
            if s <= a and b <= e:
                out[t] = k
                break
    return out


def label_boxes(probs: np.ndarray, owners: np.ndarray, n_prompts: int, box_threshold: float,
                text_threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Queries x tokens sigmoid probabilities -> (kept query indices, their prompt index, score).

    A query's score is its highest probability over the prompts' tokens (Grounding DINO's box
    confidence, as in Grounded-SAM, but over prompt tokens only: the special tokens and dots name
    nothing); it is kept when the score exceeds `box_threshold`. Its label is the prompt whose tokens
    have the highest mean probability, i.e. the phrase supported as a whole ("police car" over "car"
    only when both words fire), and the query is dropped when that mean does not exceed
    `text_threshold`. Labels are therefore always prompts, never fragments of one."""
    q = probs.shape[0]
    if q == 0 or n_prompts == 0 or not (owners >= 0).any():
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0)
    mean = np.full((q, n_prompts), -1.0)
    for k in range(n_prompts):
        cols = np.flatnonzero(owners == k)
        if len(cols):
            mean[:, k] = probs[:, cols].mean(axis=1)
    score = probs[:, owners >= 0].max(axis=1)
    label = mean.argmax(axis=1)
    keep = np.flatnonzero((score > box_threshold) & (mean[np.arange(q), label] > text_threshold))
    return keep, label[keep], score[keep]


def iou(box: np.ndarray, others: np.ndarray) -> np.ndarray:
    """IoU of one x0 y0 x1 y1 box with each row of `others`."""
    x0 = np.maximum(box[0], others[:, 0])
    y0 = np.maximum(box[1], others[:, 1])
    x1 = np.minimum(box[2], others[:, 2])
    y1 = np.minimum(box[3], others[:, 3])
    inter = np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)
    area = lambda b: np.clip(b[..., 2] - b[..., 0], 0, None) * np.clip(b[..., 3] - b[..., 1], 0, None)  # noqa: E731
    union = area(box) + area(others) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, labels: np.ndarray, iou_threshold: float, per_label: bool) -> np.ndarray:
    """Greedy non-maximum suppression: indices kept, highest score first (ties: lower index first).
    A box is dropped when its IoU with a kept box (of the same label, when `per_label`) exceeds
    `iou_threshold`; 1.0 keeps every box."""
    order = np.argsort(-scores, kind="stable")
    kept: list[int] = []
    for i in order:
        if kept and iou_threshold < 1.0:
            k = np.asarray(kept)
            if per_label:
                k = k[labels[k] == labels[i]]
            if len(k) and (iou(boxes[i], boxes[k]) > iou_threshold).any():
                continue
        kept.append(int(i))
    return np.asarray(kept, np.int64)
