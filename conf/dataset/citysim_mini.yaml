# A small quick benchmark for demos: the planned tasks of scenes 1 (small) and 3 (large) of a
# 48-task plan, 16 tasks of all three difficulties, generated in well under a minute.
name: citysim
size: 48
subset: false
seed: 0
scenes: ["1", "3"]
cache_dir: ""
workers: 2
progress: true
