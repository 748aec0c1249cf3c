# The Human baseline: a person flies each task in the browser (`avos agent=human`, docs/web.md).
# No perception and no reasoning stage: the person sees the view and decides, Stop included.
name: human
perceiver:
  name: none
reasoner:
  name: none
planner:
  name: human
  step_limit: ${runner.step_limit}  # shown on the page
  workers: ${runner.workers}  # refused unless 1: the page is served by this process
  backend: ${runner.backend}  # refused unless local, for the same reason
