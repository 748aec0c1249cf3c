"""Grounding DINO and SAM through Hugging Face transformers: loading (local directory or the hub
cache, never a download unless allowed) and one frame's inference. Imported only when a
`grounded_sam` segmenter is built, so the default install needs neither torch nor transformers."""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from avos_core.errors import AvosError

from avos_plugins.grounded_sam.boxes import label_boxes, nms, text_passes, token_owners

import torch
import transformers
from transformers import AutoConfig, AutoProcessor, GroundingDinoForObjectDetection, SamModel

WHO = "segmenter 'grounded_sam'"
DTYPES = {"float32": torch.float32, "float16": torch.float16, "bfloat16": torch.bfloat16}


def resolve_device(requested: str, cuda_available: bool) -> str:
    """`auto` -> cuda when torch sees a CUDA device, else cpu; `cuda` without one is refused."""
    if requested == "auto":
        return "cuda" if cuda_available else "cpu"
    if requested == "cuda" and not cuda_available:
        raise AvosError(f"{WHO}: segmenter.device=cuda but torch {torch.__version__} sees no CUDA device "
                        "(a CPU build, no driver, or CUDA_VISIBLE_DEVICES empty); use segmenter.device=cpu or auto")
    return requested


def resolve_dtype(requested: str, device: str) -> "torch.dtype":
    """`auto` -> float16 on cuda, float32 on cpu (half precision on a CPU is slow where it runs at all)."""
    if requested == "auto":
        return torch.float16 if device == "cuda" else torch.float32
    if requested == "float16" and device == "cpu":
        raise AvosError(f"{WHO}: segmenter.dtype=float16 needs device cuda (CPU kernels lack half precision for "
                        "these models); use float32 or bfloat16 on the CPU")
    return DTYPES[requested]


def _is_path(ref: str) -> bool:
    return ref.startswith(("/", "./", "../", "~")) or Path(ref).expanduser().is_dir()


def load(kind: str, ref: str, model_cls: Any, model_type: str, *, allow_download: bool, cache_dir: str,
         device: str, dtype: "torch.dtype") -> tuple[Any, Any]:
    """(model, processor) of `ref`, a local directory or a hub id found in the cache; one line naming
    the field, the reference and how to get it when it is missing or is not a `model_type` model."""
    field = f"segmenter.{kind}"
    local = _is_path(ref)
    path = str(Path(ref).expanduser()) if local else ref
    if local and not Path(path).is_dir():
        raise AvosError(f"{WHO}: {field}={ref!r} is not a directory (a model saved with save_pretrained, or a hub id "
                        "such as IDEA-Research/grounding-dino-tiny)")
    opts = {"local_files_only": local or not allow_download, "cache_dir": cache_dir or None}
    try:
        config = AutoConfig.from_pretrained(path, **opts)
    except (OSError, ValueError) as exc:
        if local:
            raise AvosError(f"{WHO}: {field}={ref!r} holds no model config.json ({_first_line(exc)})") from None
        cache = cache_dir or os.environ.get("HF_HUB_CACHE") or str(Path(os.environ.get("HF_HOME", "~/.cache/huggingface"))
                                                                      / "hub")
        how = "downloads are off (HF_HUB_OFFLINE=1)" if os.environ.get("HF_HUB_OFFLINE", "") not in ("", "0") else \
            ("the download failed" if allow_download else "downloads are off (segmenter.allow_download=false)")
        raise AvosError(f"{WHO}: {field}={ref!r} is not in the Hugging Face cache ({cache}) and {how}; fetch it once "
                        f"with `hf download {ref}` on a machine with network, or set {field} to a local directory"
                        ) from None
    if config.model_type != model_type:
        raise AvosError(f"{WHO}: {field}={ref!r} is a {config.model_type!r} model, not {model_type!r}")
    try:
        model, info = model_cls.from_pretrained(path, dtype=dtype, output_loading_info=True, **opts)
        processor = AutoProcessor.from_pretrained(path, **opts)
    except (OSError, ValueError) as exc:
        raise AvosError(f"{WHO}: {field}={ref!r} cannot be loaded: {_first_line(exc)}") from None
    if info.get("missing_keys"):  # transformers would fill them with random weights and go on
        miss = sorted(info["missing_keys"])
        raise AvosError(f"{WHO}: {field}={ref!r} lacks {len(miss)} weight(s) of a {model_type} model "
                        f"(e.g. {miss[0]}): an incomplete or foreign checkpoint")
    return model.to(device).eval(), processor


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


@dataclass
class Found:
    """One frame's detections before masks: pixel boxes x0 y0 x1 y1, prompt indices, scores."""

    boxes: np.ndarray
    prompt: np.ndarray
    scores: np.ndarray


class GroundedSam:
    """The two models on one device; `detect` then `masks` for each frame."""

    def __init__(self, cfg: Any):
        transformers.logging.set_verbosity_error()  # load reports and progress bars are not avos's output
        transformers.utils.logging.disable_progress_bar()
        self.cfg = cfg
        self.device = resolve_device(cfg.device, torch.cuda.is_available())
        self.dtype = resolve_dtype(cfg.dtype, self.device)
        common = dict(allow_download=cfg.allow_download, cache_dir=cfg.cache_dir, device=self.device, dtype=self.dtype)
        self.detector, self.det_proc = load("detector", cfg.detector, GroundingDinoForObjectDetection, "grounding-dino",
                                            **common)
        self.sam, self.sam_proc = load("sam", cfg.sam, SamModel, "sam", **common)
        self.tokenizer = self.det_proc.tokenizer
        self.max_tokens = int(self.detector.config.max_text_len)

    def _tokens(self, text: str) -> int:
        return len(self.tokenizer(text)["input_ids"])

    @torch.inference_mode()
    def detect(self, rgb: np.ndarray, prompts: Sequence[str]) -> Found:
        h, w = rgb.shape[:2]
        passes = text_passes(prompts, self._tokens, self.max_tokens)
        # every text pass of the frame in one batch: the image repeated, one text per row
        img = self.det_proc.image_processor(images=[rgb] * len(passes), return_tensors="pt")
        enc = self.tokenizer([p.text for p in passes], padding="longest", truncation=True, max_length=self.max_tokens,
                             return_offsets_mapping=True, return_tensors="pt")
        offsets = enc.pop("offset_mapping").tolist()
        out = self.detector(pixel_values=img["pixel_values"].to(self.device, self.dtype),
                            pixel_mask=img["pixel_mask"].to(self.device),
                            **{k: v.to(self.device) for k, v in enc.items()})
        logits = out.logits.float().cpu().numpy()
        cxcywh = out.pred_boxes.float().cpu().numpy().astype(np.float64)
        boxes, labels, scores = [], [], []
        for b, tp in enumerate(passes):
            n = int(enc["attention_mask"][b].sum())
            with np.errstate(over="ignore"):
                probs = 1.0 / (1.0 + np.exp(-logits[b, :, :n].astype(np.float64)))
            keep, lab, sc = label_boxes(probs, token_owners(offsets[b][:n], tp.spans), len(tp.prompts),
                                        self.cfg.box_threshold, self.cfg.text_threshold)
            c = cxcywh[b, keep]
            xyxy = np.stack([c[:, 0] - c[:, 2] / 2, c[:, 1] - c[:, 3] / 2, c[:, 0] + c[:, 2] / 2, c[:, 1] + c[:, 3] / 2], 1)
            boxes.append(np.clip(xyxy * [w, h, w, h], 0, [w, h, w, h]))
            labels.append(np.asarray(tp.prompts, np.int64)[lab])
            scores.append(sc)
        boxes_a, labels_a, scores_a = np.concatenate(boxes), np.concatenate(labels), np.concatenate(scores)
        kept = nms(boxes_a, scores_a, labels_a, self.cfg.nms_iou, self.cfg.nms_scope == "label")[: self.cfg.max_boxes]
        return Found(boxes_a[kept], labels_a[kept], scores_a[kept])

    @torch.inference_mode()
    def masks(self, rgb: np.ndarray, boxes: np.ndarray) -> np.ndarray:
        """N x H x W bool: SAM's single best mask for each box, at the frame's size; one image
        embedding per frame, the boxes decoded `sam_batch_size` at a time."""
        h, w = rgb.shape[:2]
        if len(boxes) == 0:
            return np.zeros((0, h, w), bool)
        inp = self.sam_proc(images=[rgb], input_boxes=[boxes.tolist()], return_tensors="pt")
        emb = self.sam.get_image_embeddings(inp["pixel_values"].to(self.device, self.dtype))
        out = []
        step = self.cfg.sam_batch_size
        for s in range(0, len(boxes), step):
            pred = self.sam(image_embeddings=emb, input_boxes=inp["input_boxes"][:, s:s + step].to(self.device, self.dtype),
                            multimask_output=False)
            m = self.sam_proc.image_processor.post_process_masks(pred.pred_masks.float().cpu(), inp["original_sizes"],
                                                                 inp["reshaped_input_sizes"])[0]
            out.append(m[:, 0].numpy().astype(bool))
        return np.concatenate(out)
