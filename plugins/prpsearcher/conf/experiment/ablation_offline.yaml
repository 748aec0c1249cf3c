# @package _global_
# The offline reasoner's abilities, each switched off in turn (docs/prpsearcher.md, "The offline
# reasoner's abilities"): PRPSearcher with all of them, without reading (OCR), without far
# sighting, without the initial look-around, without the text's context.
# Run: avos +experiment=ablation_offline
defaults:
  - override /agent: prpsearcher
hydra:
  mode: MULTIRUN
  sweeper:
    params:
      +ablation: full,ocr_off,sighting_off,scan_off,context_off
