"""The shared stop rule: every agent identifies the target through the same typed query."""
from __future__ import annotations

import numpy as np

from avos_core.interfaces import LLM, Memory
from avos_core.queries import TargetIdentificationQuery
from avos_core.types import Observation, TaskView


def identify_target(llm: LLM, obs: Observation, task: TaskView, target_image: np.ndarray, memory: Memory) -> bool:
    """Ask whether the target is in the current view, over the candidate regions a perceiver put in
    ``memory.candidates`` (none: the whole view); counts the queries and the positive answers."""
    cands = list(getattr(memory, "candidates", []))
    q = TargetIdentificationQuery(task.target_text, obs.rgb, target_image, task.category, cands)
    ans = llm.ask(q, memory.counters)
    memory.counters["identify_queries"] += 1
    if ans.identified:
        memory.counters["identified"] += 1
    return bool(ans.identified)
