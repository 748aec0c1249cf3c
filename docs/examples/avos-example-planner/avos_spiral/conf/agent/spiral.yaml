# The spiral example agent: no perception or reasoning, the spiral planner.
name: spiral
perceiver:
  name: none
reasoner:
  name: none
planner:
  name: spiral
  leg: 1
