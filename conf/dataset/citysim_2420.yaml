# The full 2420-task citysim benchmark with the paper's distributions (generated on first use).
name: citysim
size: 2420
subset: false
seed: 0
scenes: []
cache_dir: ""
workers: 2
progress: true
