# Ground-truth segmenter with a distance-dependent miss / look-alike confusion model (docs/prpsearcher.md).
name: gt
seed: ${seed}
min_pixels: 12
near_distance: 15.0
far_distance: 100.0
miss_near: 0.02
miss_far: 0.5
confusion_near: 0.0
confusion_far: 0.4
