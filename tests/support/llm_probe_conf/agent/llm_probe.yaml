# The LLM tests' probe agent (tests/support/llm_probe.py): one objects query per task, one action query per step.
name: llm_probe
perceiver:
  name: none
reasoner:
  name: none
planner:
  name: llm_probe
  ask_objects: true
