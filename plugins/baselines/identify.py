"""Identification candidates; the stop rule itself is the core's `avos_core.identify.identify_target`."""
from __future__ import annotations

from typing import Optional

import numpy as np

from avos_core.identify import identify_target  # noqa: F401  (re-exported for the planners)
from avos_core.queries import Candidate
from avos_nav.queries import candidate_from_detection
from avos_core.types import Detections, Observation


def candidates_from(det: Optional[Detections], obs: Observation, classes: set[str], limit: int) -> list[Candidate]:
    """The `limit` largest detections of `classes`, with their median range from the agent's own depth sensor."""
    if det is None or len(det) == 0 or limit <= 0:
        return []
    keep = [i for i, lbl in enumerate(det.labels) if lbl in classes]
    if not keep:
        return []
    areas = det.areas()[keep]
    out = []
    for j in np.argsort(-areas, kind="stable")[:limit]:
        i = keep[int(j)]
        out.append(candidate_from_detection(det, i, obs))
    return out
