"""segmenter=grounded_sam at the paper's model sizes on this machine's CPU: Grounding DINO Swin-T
and SAM ViT-H (or -B) built from their published configurations with random weights (no download:
the compute is the real models', the detections are not), one 640x480 citysim-sized frame with the
released code's prompts count. Prints seconds per frame for the detector and for SAM.

    python bench/bench_grounded_sam.py [vit-b|vit-h]   (needs the [vision] extra; about 4 GB of memory for vit-h)
"""
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "support"))

# initializer_range: SamVisionConfig's default (1e-10) makes random activations denormal, which a CPU
# computes about 50x slower than real weights' normal values
SAM_VISION = {"vit-b": dict(hidden_size=768, num_hidden_layers=12, num_attention_heads=12, global_attn_indexes=[2, 5, 8, 11]),
              "vit-h": dict(hidden_size=1280, num_hidden_layers=32, num_attention_heads=16,
                            global_attn_indexes=[7, 15, 23, 31])}


def main() -> None:
    try:
        import torch
        from transformers import (BertConfig, BertTokenizer, GroundingDinoConfig, GroundingDinoForObjectDetection,
                                  GroundingDinoProcessor, SamConfig, SamModel, SamProcessor, SamVisionConfig, SwinConfig)
        from transformers.models.grounding_dino.image_processing_pil_grounding_dino import GroundingDinoImageProcessorPil
        from transformers.models.sam.image_processing_pil_sam import SamImageProcessorPil
        from transformers.utils import logging
    except ImportError:
        print("bench_grounded_sam: skipped (pip install -e .[vision])")
        return
    from tiny_grounded_sam import WORDS

    from avos_core.config import build
    from avos_core.types import Intrinsics, Observation, Pose

    variant = sys.argv[1] if len(sys.argv) > 1 else "vit-b"
    logging.set_verbosity_error()
    logging.disable_progress_bar()
    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        vocab = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", *dict.fromkeys(WORDS)]
        # grounding-dino-tiny's published architecture: Swin-T backbone, BERT-base text encoder
        swin = SwinConfig(embed_dim=96, depths=[2, 2, 6, 2], num_heads=[3, 6, 12, 24], window_size=7, image_size=224,
                          out_features=["stage2", "stage3", "stage4"], out_indices=[2, 3, 4])
        det_cfg = GroundingDinoConfig(backbone_config=swin, text_config=BertConfig(vocab_size=30522))
        GroundingDinoForObjectDetection(det_cfg).save_pretrained(root / "det")
        GroundingDinoProcessor(image_processor=GroundingDinoImageProcessorPil(),
                               tokenizer=BertTokenizer(vocab={w: i for i, w in enumerate(vocab)})).save_pretrained(root / "det")
        SamModel(SamConfig(vision_config=SamVisionConfig(initializer_range=0.02, **SAM_VISION[variant]))).save_pretrained(root / "sam")
        SamProcessor(image_processor=SamImageProcessorPil()).save_pretrained(root / "sam")
        seg = build("segmenter", {"name": "grounded_sam", "detector": str(root / "det"), "sam": str(root / "sam"),
                                  "box_threshold": 0.0, "text_threshold": 0.0, "device": "cpu"}, "segmenter")
        rgb = (np.random.default_rng(0).random((480, 640, 3)) * 255).astype(np.uint8)
        obs = Observation(rgb, np.full((480, 640), 50.0, np.float32), Pose(0, 0, 10), Intrinsics())
        prompts = ["building", "shop", "signboard", "car", "tree", "road", "sidewalk"]
        seg.segment(obs, prompts)  # warm-up
        t0 = time.perf_counter()
        found = seg.models.detect(rgb, prompts)
        t1 = time.perf_counter()
        seg.models.masks(rgb, found.boxes)
        t2 = time.perf_counter()
        print(f"grounded_sam on CPU ({torch.get_num_threads()} threads), 640x480, {len(prompts)} prompts, "
              f"Grounding DINO Swin-T: {t1 - t0:.2f} s/frame; SAM {variant} for {len(found.boxes)} boxes: {t2 - t1:.2f} s/frame")


if __name__ == "__main__":
    main()
