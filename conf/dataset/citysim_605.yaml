# The default benchmark: the stratified 605-task subset of the 2420-task citysim benchmark
# (generated on first use into the cache: $AVOS_CACHE or ~/.cache/avos).
name: citysim
size: 2420
subset: true
seed: 0
scenes: []
cache_dir: ""
workers: 2
progress: true
