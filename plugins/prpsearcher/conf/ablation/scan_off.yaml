# @package _global_
# No look-around: the first three steps follow the advice like every other step.
agent:
  planner:
    initial_scan: false
