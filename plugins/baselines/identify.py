"""The shared stop rule: the same typed target-identification query PRPSearcher uses."""
from __future__ import annotations

from typing import Optional

import numpy as np

from avos_core.interfaces import Memory
from avos_core.queries import Candidate, TargetIdentificationQuery
from avos_core.types import Detections, Observation, TaskView


def candidates_from(det: Optional[Detections], obs: Observation) -> list[Candidate]:
    """Segmenter detections as identification candidates, with their median depth from the agent's sensor."""
    if det is None or len(det) == 0:
        return []
    out = []
    for mask, box, label, score in zip(det.masks, det.boxes, det.labels, det.scores):
        d = obs.depth[mask]
        d = d[np.isfinite(d) & (d < obs.max_depth - 1e-3)]
        out.append(Candidate(tuple(float(b) for b in box), label, float(score),
                             float(np.median(d)) if len(d) else None, mask))
    return out


def identify_target(llm, obs: Observation, task: TaskView, target_image: np.ndarray, memory: Memory) -> bool:
    """Ask whether the target is in the current view; counts the calls and positive answers."""
    cands = candidates_from(getattr(memory, "detections", None), obs)
    q = TargetIdentificationQuery(task.target_text, obs.rgb, target_image, task.category, cands)
    ans = llm.ask(q, memory.counters)
    memory.counters["identify_queries"] += 1
    if ans.identified:
        memory.counters["identified"] += 1
    return bool(ans.identified)
