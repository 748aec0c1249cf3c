"""The `grounded_sam` segmenter: open-vocabulary segmentation from RGB alone, as the paper's
pipeline does it (Grounded-SAM: Grounding DINO boxes for the text prompts, then a SAM mask for
each box), through Hugging Face transformers (`GroundingDinoForObjectDetection`, `SamModel`).

Not privileged: it reads only `obs.rgb`, so it runs wherever the simulator gives RGB (citysim,
AirSim / EmbodiedCity). torch and transformers come with the optional extra
(`pip install -e .[vision]`); without them the segmenter refuses to start on one line. The models
load once, when the segmenter is built (at the run's start), from a local directory or the
Hugging Face cache; nothing is downloaded unless `allow_download` is true. docs/segmenters.md.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from avos_core.config import POSITIVE, InvalidConfig, check_ranges, one_of, result_neutral
from avos_core.errors import AvosError
from avos_core.hookspecs import hookimpl
from avos_core.interfaces import Segmenter
from avos_core.types import Detections, Observation


def _default_classes() -> list[str]:
    return ["road", "sidewalk", "parking lot", "lawn", "building", "shop", "signboard", "billboard", "poster", "sign",
            "pole", "car", "police car", "truck", "jeep", "bus station", "garbage station", "vending machine",
            "fire hydrant", "bench", "pavilion", "railing", "cabinet", "tree"]


@dataclass
class GroundedSamConfig:
    """Options of the Grounded-SAM segmenter (Grounding DINO + SAM)."""

    detector: str = "IDEA-Research/grounding-dino-tiny"  # Grounding DINO: hub id (from the cache) or a local directory
    sam: str = "facebook/sam-vit-huge"  # SAM variant: hub id (sam-vit-base / -large / -huge) or a local directory
    box_threshold: float = 0.4  # a box is kept when its best prompt-token probability exceeds this (released code: 0.4)
    text_threshold: float = 0.25  # ... and the mean token probability of its label's prompt exceeds this (0.25)
    nms_iou: float = 0.5  # a box overlapping a higher-scored one by more than this IoU is dropped; 1.0: no NMS
    nms_scope: str = one_of("label", ("label", "all"))  # NMS among boxes of the same label, or across all labels
    max_boxes: int = 20  # at most this many boxes per frame (the highest scores) get a SAM mask
    classes: list[str] = field(default_factory=_default_classes)  # the vocabulary (free prompts, the baselines' vocabulary prompts)
    device: str = one_of("auto", ("auto", "cpu", "cuda"))  # auto: cuda when torch sees a GPU, else cpu
    dtype: str = one_of("auto", ("auto", "float32", "float16", "bfloat16"))  # auto: float16 on cuda, float32 on cpu
    sam_batch_size: int = 16  # boxes decoded per SAM call (one image embedding per frame)
    allow_download: bool = result_neutral(False)  # false: models come only from a local directory or the cache
    cache_dir: str = result_neutral("")  # Hugging Face cache; empty: HF_HUB_CACHE, else HF_HOME/hub (~/.cache/huggingface/hub)

    def validate(self) -> None:
        check_ranges(self, {
            "box_threshold": (0, 1, "0..1", "a probability"), "text_threshold": (0, 1, "0..1", "a probability"),
            "nms_iou": (POSITIVE, 1, "0 < nms_iou <= 1", "an IoU (1.0: no NMS)"),
            "max_boxes": (1, None, ">= 1"), "sam_batch_size": (1, None, ">= 1")})
        for key in ("detector", "sam"):
            if not getattr(self, key).strip():
                raise InvalidConfig(key, getattr(self, key), "a hub model id or a local directory")
        if any(not str(c).strip() for c in self.classes):
            raise InvalidConfig("classes", list(self.classes), "non-empty class names")


class GroundedSamSegmenter(Segmenter):
    """Text prompts -> Grounding DINO boxes -> SAM masks, labelled with the prompts."""

    name = "grounded_sam"
    Config = GroundedSamConfig

    def __init__(self, cfg: GroundedSamConfig):
        super().__init__(cfg)
        try:
            from avos_plugins.grounded_sam.models import GroundedSam
        except ImportError as exc:  # the [vision] extra is missing
            raise AvosError(f"segmenter 'grounded_sam' needs torch and transformers ({exc.name} is not installed): "
                            "pip install -e .[vision]") from None
        self.models = GroundedSam(cfg)
        # concurrent episode slots share one segmenter, and one model on one device
        self._lock = threading.Lock()

    def vocabulary(self) -> list[str]:
        return list(self.cfg.classes)

    def segment(self, obs: Observation, prompts: Sequence[str]) -> Detections:
        h, w = obs.rgb.shape[:2]
        unique: list[str] = []
        for p in prompts:  # one query per phrase: the detector lowercases, so "Car" and "car" are one prompt
            if p.strip() and all(" ".join(p.lower().split()) != " ".join(u.lower().split()) for u in unique):
                unique.append(p)
        if not unique:
            return Detections.empty(h, w)
        with self._lock:
            found = self.models.detect(obs.rgb, unique)
            masks = self.models.masks(obs.rgb, found.boxes)
        keep = masks.reshape(len(masks), h * w).any(axis=1)  # an empty mask locates nothing
        return Detections(masks[keep], found.boxes[keep].astype(np.float64), [unique[i] for i in found.prompt[keep]],
                          found.scores[keep].astype(np.float64))


@hookimpl
def register_segmenters(register):
    register(GroundedSamSegmenter)


@hookimpl
def config_search_path():
    return "pkg://avos_plugins.grounded_sam.conf"  # conf/segmenter/grounded_sam.yaml
