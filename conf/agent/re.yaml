# RE baseline: a random feasible action each step (no perception or reasoning stage).
name: re
perceiver:
  name: none
reasoner:
  name: none
planner:
  name: random
  seed: ${seed}
