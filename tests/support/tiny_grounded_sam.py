"""Tiny randomly initialised Grounding DINO and SAM models, saved with save_pretrained as the real
ones are on the hub (config, safetensors weights, processor, tokenizer), so the `grounded_sam`
segmenter's real loading and inference code runs without a download. Random weights give random
boxes: what they can test is shapes, dtypes, label mapping, thresholds, NMS, batching and errors.

    python tests/support/tiny_grounded_sam.py DIR   # writes DIR/detector and DIR/sam
"""
from __future__ import annotations

import sys
from pathlib import Path

# the citysim vocabulary's words, so the prompts become real tokens (others read as [UNK])
WORDS = ("road sidewalk parking lot lawn building shop signboard billboard poster sign pole car police truck jeep bus "
         "station garbage vending machine fire hydrant bench pavilion railing cabinet tree red blue").split()


def build(root: Path, max_text_len: int = 64, seed: int = 0) -> tuple[Path, Path]:
    import torch
    from transformers import (BertConfig, BertTokenizer, GroundingDinoConfig, GroundingDinoForObjectDetection,
                              GroundingDinoProcessor, SamConfig, SamMaskDecoderConfig, SamModel, SamProcessor,
                              SamPromptEncoderConfig, SamVisionConfig, SwinConfig)
    from transformers.models.grounding_dino.image_processing_pil_grounding_dino import GroundingDinoImageProcessorPil
    from transformers.models.sam.image_processing_pil_sam import SamImageProcessorPil
    from transformers.utils import logging

    logging.set_verbosity_error()
    logging.disable_progress_bar()
    torch.manual_seed(seed)
    vocab = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", *dict.fromkeys(WORDS)]
    tok = BertTokenizer(vocab={w: i for i, w in enumerate(vocab)})
    swin = SwinConfig(window_size=7, embed_dim=8, depths=[1, 1, 1, 1], num_heads=[1, 1, 1, 1], image_size=64,
                      out_features=["stage2", "stage3", "stage4"], out_indices=[2, 3, 4])
    bert = BertConfig(vocab_size=len(vocab), hidden_size=32, num_hidden_layers=1, num_attention_heads=2,
                      intermediate_size=32, max_position_embeddings=max(64, max_text_len))
    det_cfg = GroundingDinoConfig(backbone_config=swin, text_config=bert, d_model=32, encoder_layers=1, decoder_layers=2,
                                  encoder_attention_heads=2, decoder_attention_heads=2, encoder_ffn_dim=32,
                                  decoder_ffn_dim=32, num_queries=30, encoder_n_points=2, decoder_n_points=2,
                                  max_text_len=max_text_len)
    det = root / "detector"
    GroundingDinoForObjectDetection(det_cfg).eval().save_pretrained(det)
    GroundingDinoProcessor(image_processor=GroundingDinoImageProcessorPil(size={"shortest_edge": 64, "longest_edge": 96}),
                           tokenizer=tok).save_pretrained(det)
    sam_cfg = SamConfig(
        vision_config=SamVisionConfig(hidden_size=16, output_channels=16, num_hidden_layers=2, num_attention_heads=2,
                                      image_size=64, patch_size=8, mlp_dim=32, global_attn_indexes=[1], window_size=4,
                                      num_pos_feats=8, initializer_range=0.02),  # the default 1e-10 gives denormals
        prompt_encoder_config=SamPromptEncoderConfig(hidden_size=16, image_size=64, patch_size=8, mask_input_channels=4),
        mask_decoder_config=SamMaskDecoderConfig(hidden_size=16, mlp_dim=32, num_hidden_layers=2, num_attention_heads=2,
                                                 iou_head_hidden_dim=16))
    sam = root / "sam"
    SamModel(sam_cfg).eval().save_pretrained(sam)
    SamProcessor(image_processor=SamImageProcessorPil(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64},
                                                      mask_size={"longest_edge": 16},
                                                      mask_pad_size={"height": 16, "width": 16})).save_pretrained(sam)
    return det, sam


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python tests/support/tiny_grounded_sam.py DIR")
    d, s = build(Path(sys.argv[1]))
    print(f"segmenter.detector={d} segmenter.sam={s}")
