# The offline reasoner: commonsense table + OpenCV, no network, deterministic (docs/prpsearcher.md).
name: offline
seed: ${seed}
identify_threshold: 0.65
confirm_distance: 17.0
default_action: forward
