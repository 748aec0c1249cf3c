"""PRPSearcher's own queries: the attraction map's scores (eq. 6) and the IPT planning prompt (eq. 15)."""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import ClassVar, Optional

import numpy as np

from avos_core.queries import NUMBER, Candidate, ParseError, Query, bool_word, find_action, fraction, json_in, norm_class, strip_fence
from avos_core.types import Action
from avos_nav.geometry import same_place
from avos_nav.motion import action_toward_offset, loses_base
from avos_nav.offline import OfflineKit


@dataclass
class Advice:
    """One piece of advice in the planning prompt: an action and its strength."""

    action: Action
    probability: float = 1.0  # exploitation: the attraction at the goal; exploration: reward fraction


@dataclass
class PlanAnswer:
    """Answer of `PlanningQuery`."""

    action: Action
    identified: bool = False
    source: str = "model"  # model, exploitation, exploration, default, identified, fallback, approach, landmark, pursuit
    candidate: int = -1  # the candidate the answer flies toward ("approach"), -1 when none
    confidence: float = 1.0  # how much that candidate looked like the target (offline: its score, 0 for a landmark; a model's answer: 1)


@dataclass
class AttractionQuery(Query):
    """A(c) in [0, 1] per class: how likely approaching it leads to the target (paper eq. 6)."""

    kind: ClassVar[str] = "attraction"
    classes: tuple[str, ...]
    target_text: str
    target_image: Optional[np.ndarray] = None
    category: Optional[str] = None

    def variables(self) -> dict[str, str]:
        return {"classes": ", ".join(self.classes), "target_text": self.target_text,
                "category": self.category or "unknown"}

    def images(self) -> dict[str, np.ndarray]:
        return {"target": self.target_image} if self.target_image is not None else {}

    def parse(self, text: str) -> dict[str, float]:
        out: dict[str, float] = {}
        data = json_in(text)
        if isinstance(data, dict):
            lookup = {norm_class(k): v for k, v in data.items()}
            for c in self.classes:
                v = lookup.get(norm_class(c))
                if isinstance(v, (int, float)) or (isinstance(v, str) and re.fullmatch(r"\s*" + NUMBER + r"\s*", v)):
                    m = re.match(r"\s*" + NUMBER, str(v))
                    out[c] = fraction(m.group(1), m.group(2))
        if not out:
            low = strip_fence(text).lower()
            for c in self.classes:
                m = re.search(r"\b" + re.escape(c.lower()) + r"s?\b[^\d\n]{0,12}" + NUMBER, low)
                if m:
                    out[c] = fraction(m.group(1), m.group(2))
        if not out:
            nums = re.findall(NUMBER, strip_fence(text))
            if len(nums) == len(self.classes):
                out = {c: fraction(v, p) for c, (v, p) in zip(self.classes, nums)}
        if not out:
            raise ParseError(f"no attraction scores for {list(self.classes)} in reply {text[:80]!r}")
        return {c: out.get(c, 0.0) for c in self.classes}

    def fallback(self) -> dict[str, float]:
        return {c: 0.5 for c in self.classes}

    def answer_offline(self, kit: OfflineKit) -> dict[str, float]:
        return {c: round(kit.relatedness(c, self.target_text, self.category), 2) for c in self.classes}


# exploitation (the default): the advice the query carried; stop only when asked for: a Stop after a
# failed answer ends the episode and shows a bad endpoint as a lower SR with no error
FALLBACKS = ("exploitation", "exploration", "forward", "stop")


@dataclass
class PlanningQuery(Query):
    """The IPT planning prompt (paper eq. 15): next action and whether the target is identified.

    Carries the exploitation advice with its attraction as a probability (always, when there
    is one), the exploration advice only when the IPT condition held, and the feasible moves.
    `parse` rejects an action outside `actions` so that the LLM re-asks.
    """

    kind: ClassVar[str] = "planning"
    target_text: str
    view: np.ndarray
    feasible: tuple[Action, ...]
    target_image: Optional[np.ndarray] = None
    category: Optional[str] = None
    exploitation: Optional[Advice] = None
    exploration: Optional[Advice] = None
    candidates: list[Candidate] = field(default_factory=list)
    fallback_mode: str = "exploitation"  # one of FALLBACKS
    task_id: str = ""
    step: int = 0
    step_x: float = 10.0  # the scene's horizontal move, metres (offline: to plan an approach)
    step_z: float = 5.0  # the scene's vertical move, metres
    pursuit: Optional[Advice] = None  # the move toward a candidate sighted at an earlier step, while it is pursued (probability: its score, `recalled`'s)
    max_depression: Optional[float] = 30.0  # degrees below the horizon past which an approach descends first (planner's setting)
    onward: tuple[Action, ...] = ()  # feasible moves that neither undo the last move nor return to a recent pose (empty: all feasible)
    fov: Optional[tuple[float, float]] = None  # (half horizontal, half vertical) degrees of the view: an approach keeps its candidate in view (None: off)
    recalled: Optional[tuple[tuple[float, float, float], float]] = None  # the place last flown to as a sighting, (ahead, left, up) metres from the UAV, and its score: the pursued one while `pursuit` is given, kept when reached, dropped when ruled out

    @property
    def actions(self) -> tuple[Action, ...]:
        return tuple(self.feasible) + (Action.STOP,)

    def variables(self) -> dict[str, str]:
        exploit = (f"Exploitation advice: {self.exploitation.action.value} approaches the target with a probability of "
                   f"{100 * self.exploitation.probability:.0f}%." if self.exploitation else
                   "Exploitation advice: none yet (no object related to the target has been seen).")
        explore = (f"Inspiration: there are places you have not checked yet; {self.exploration.action.value} explores "
                   f"the most unknown space." if self.exploration else "")
        if self.pursuit:
            explore += (f" You were flying toward a region that looked like the target with a probability of "
                        f"{100 * self.pursuit.probability:.0f}%; {self.pursuit.action.value} continues toward it.")
        cands = "; ".join(c.describe() for c in self.candidates) or "none"
        return {"target_text": self.target_text, "category": self.category or "unknown",
                "exploitation_advice": exploit, "exploration_advice": explore,
                "actions": ", ".join(a.value for a in self.actions), "candidates": cands}

    def images(self) -> dict[str, np.ndarray]:
        out = {"target": self.target_image} if self.target_image is not None else {}
        out["view"] = self.view
        return out

    def parse(self, text: str) -> PlanAnswer:
        data = json_in(text)
        identified = None
        action = None
        if isinstance(data, dict):
            raw = data.get("action")
            if raw is not None:
                action = find_action(str(raw), self.actions)
            flag = data.get("identified", data.get("target_identified"))
            identified = bool_word(flag) if isinstance(flag, str) else (flag if isinstance(flag, bool) else None)
        if action is None:
            action = find_action(text, tuple(Action))
            if action is not None and action not in self.actions:
                raise ParseError(f"action {action.value!r} is not feasible now; valid: "
                                 f"{', '.join(a.value for a in self.actions)}")
        if action is None:
            raise ParseError(f"no action in reply {text[:80]!r}; valid: {', '.join(a.value for a in self.actions)}")
        if identified is None:
            m = re.search(r"identified\W{0,3}(\w+)", text.lower())
            identified = bool(m and bool_word(m.group(1)))
        identified = bool(identified) or action is Action.STOP
        return PlanAnswer(Action.STOP if identified else action, identified, "model")

    def fallback(self) -> PlanAnswer:
        """exploitation: the exploitation advice, else the exploration advice, else Go Forward when
        feasible, else the first feasible move; exploration skips the first, forward the first two;
        stop (only when chosen) stops."""
        mode = self.fallback_mode
        if mode == "exploitation" and self.exploitation:
            return PlanAnswer(self.exploitation.action, False, "fallback")
        if mode in ("exploitation", "exploration") and self.exploration:
            return PlanAnswer(self.exploration.action, False, "fallback")
        if mode != "stop" and Action.GO_FORWARD in self.feasible:
            return PlanAnswer(Action.GO_FORWARD, False, "fallback")
        if mode != "stop" and self.feasible:
            return PlanAnswer(self.feasible[0], False, "fallback")
        if mode != "stop":
            return PlanAnswer(Action.TURN_LEFT, False, "fallback")  # a turn never leaves the cell
        return PlanAnswer(Action.STOP, False, "fallback")

    def answer_offline(self, kit: OfflineKit) -> PlanAnswer:
        """The appendix's rule: identified -> Stop; a candidate that looks like the target but is too
        far to confirm -> the move toward it (what a model does with the view); else the pursuit of
        one sighted earlier; else the exploitation advice with probability equal to its
        attraction, else the exploration advice when given, else the default."""
        ok, _, _ = kit.identify(self.target_image, self.view, self.target_text, self.category, self.candidates,
                                recalled=self.recalled)
        if ok:
            return PlanAnswer(Action.STOP, True, "identified")
        seen, score = kit.sighting(self.target_image, self.view, self.target_text, self.category, self.candidates)
        aim = self.candidates[seen].aim if seen >= 0 else None
        if aim is not None and self.pursuit is not None and self.recalled is not None \
                and not same_place(aim, self.recalled[0]) \
                and score < self.recalled[1] - getattr(kit, "pursuit_margin", float("inf")):
            seen = -1  # a weaker look-alike elsewhere on the way: keep flying to the stronger sighting
        if seen >= 0 and self.candidates[seen].aim is not None and self.feasible:
            offset = self.candidates[seen].aim
            turns = (Action.TURN_LEFT, Action.TURN_RIGHT)
            # the level camera loses what lies steeply below: descend first (max_depression)
            move = action_toward_offset(offset, list(self.feasible), self.step_x, self.step_z, self.max_depression, self.fov)
            low = self.candidates[seen].low
            # no move gets nearer to it in front (turning away would lose it), or every nearer one would
            # drop its base below the view: judge it from here
            stuck = move in turns and abs(offset[1]) < offset[0]
            overshoot = move not in turns and self.fov is not None and low is not None \
                and loses_base(offset, low, list(self.feasible), self.step_x, self.step_z, self.fov)
            if (stuck or overshoot) and kit.identify(self.target_image, self.view, self.target_text, self.category,
                                                     self.candidates, closer=False, recalled=self.recalled)[0]:
                return PlanAnswer(Action.STOP, True, "identified")
            if stuck:
                move = None  # a turn would only swing back at the next step: search on instead
            elif self.onward:
                # prefer moves that neither undo the last one nor revisit a pose (else it alternates
                # Go Left / Go Right beside a place it cannot reach); a nearer move beats neither
                onward = action_toward_offset(offset, list(self.onward), self.step_x, self.step_z, self.max_depression,
                                              self.fov)
                if onward not in turns or move in turns:
                    move = onward
            if move is not None:
                return PlanAnswer(move, False, "approach", seen, score)
        if self.pursuit is not None:
            return PlanAnswer(self.pursuit.action, False, "pursuit")
        landmark = getattr(kit, "landmark", None)  # a kit without it (an older or third-party one) reads no names
        mark = landmark(self.view, self.target_text, self.candidates) if landmark is not None else -1
        if mark >= 0 and self.candidates[mark].offset is not None and self.feasible:
            # a neighbour the text names, read far off: the target stands beside it
            move = action_toward_offset(self.candidates[mark].offset, list(self.onward or self.feasible), self.step_x,
                                        self.step_z, self.max_depression)
            if move not in (Action.TURN_LEFT, Action.TURN_RIGHT):
                return PlanAnswer(move, False, "landmark", mark, 0.0)  # a neighbour, not the target
        rng = kit.rng(self.kind, self.task_id, self.step)
        inspiration = getattr(kit, "inspiration", 0.0)
        # the paper: exploration advice in the prompt "reminds the agent to shift its focus toward
        # exploring unknown spaces"; with a certain exploitation advice it would otherwise never be taken
        if self.exploration is not None and inspiration > 0 and rng.random() < inspiration:
            return PlanAnswer(self.exploration.action, False, "exploration")
        if self.exploitation is not None and rng.random() < self.exploitation.probability:
            return PlanAnswer(self.exploitation.action, False, "exploitation")
        if self.exploration is not None:
            return PlanAnswer(self.exploration.action, False, "exploration")
        return PlanAnswer(kit.default_action(self.feasible, rng), False, "default")
