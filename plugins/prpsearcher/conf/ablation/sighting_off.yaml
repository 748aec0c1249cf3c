# @package _global_
# No far sighting: nothing beyond confirmation range is flown to or pursued; the advice alone steers.
llm:
  sight_threshold: 2.0
agent:
  planner:
    pursue: false
