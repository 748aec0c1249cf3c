"""The six kinds of component, plus the dataset source and the per-episode memory.

Every component class carries its registered `name` and a documented `Config` dataclass; the
core validates a config node against that dataclass before calling the constructor.
An agent is Perceiver -> Reasoner -> Planner sharing one `Memory`; a stage a method does not
need is the registered no-op ``none``. Stages receive the Segmenter and the LLM; they never
see the Simulator: what an agent knows arrives in its `TaskView` and its `Observation`s.
The simulator's ground truth (instance and class ids, `Simulator.privileged_frame()`) reaches
only a segmenter that declares ``privileged = True``, through `Segmenter.observe_privileged`.
"""
from __future__ import annotations

import abc
import dataclasses
from collections import Counter
from dataclasses import dataclass
from typing import Any, ClassVar, Optional, Sequence

from avos_core.errors import AvosError
from avos_core.types import Action, Decision, Detections, Observation, Segmentation, StepOutcome, Task, TaskView


@dataclass
class NoConfig:
    """A component without options."""


class Component:
    """Base of every pluggable component."""

    name: ClassVar[str] = ""
    Config: ClassVar[type] = NoConfig

    def __init__(self, cfg: Any):
        self.cfg = cfg
        # built without the config validation (tests, notebooks): still run the config checks
        check_choices(cfg, next((k.path for k in KINDS.values() if isinstance(self, k.base)), self.name))


def check_choices(cfg: Any, where: str) -> None:
    """The config checks of a component's config dataclass, `where` being its node (``agent.planner``).

    The one mechanism, run by `avos_core.config.validate` before any episode and by every
    component's constructor: a field declared with `avos_core.config.one_of` must hold one of its
    choices, then the ``validate(self)`` method of every class of the dataclass's MRO that defines
    one runs, base classes first (a subclass adds checks, it need not call ``super()``). A check
    raises `avos_core.errors.InvalidConfig` naming the field; it is raised again here with `where`.
    """
    from avos_core.errors import InvalidConfig

    if not dataclasses.is_dataclass(cfg):
        return
    try:
        for f in dataclasses.fields(cfg):
            choices = f.metadata.get("choices")
            value = getattr(cfg, f.name)
            if choices and value not in choices:
                raise InvalidConfig(f.name, value, choices)
        for klass in reversed(type(cfg).__mro__):
            check = klass.__dict__.get("validate")
            if callable(check):
                check(cfg)
    except InvalidConfig as exc:
        if exc.where:
            raise
        raise exc.at(where) from None


class Simulator(Component, abc.ABC):
    """A world the runner flies the UAV in."""

    # True: `privileged_frame` gives each view's ground truth; a run pairing a privileged segmenter
    # with a simulator without it is refused at start
    ground_truth: ClassVar[bool] = False

    @abc.abstractmethod
    def reset(self, task: Task) -> Observation:
        """Load the task's scene, place the UAV at the start pose, return the first observation."""

    @abc.abstractmethod
    def step(self, action: Action) -> StepOutcome:
        """Execute a move; a refused move leaves the UAV where it was and says why."""

    @abc.abstractmethod
    def target_visible(self) -> bool:
        """Success oracle, for the runner only: is the target seen, unoccluded, in the current view?"""

    def privileged_frame(self) -> Optional[Segmentation]:
        """Ground truth of the current view (instance ids permuted per episode, class ids), or None.

        Privileged: the runner passes it only to segmenters with ``privileged = True``, never to a
        stage; a simulator that gives it sets ``ground_truth = True``, the default is None.
        """
        return None

    def check_task(self, task: Task) -> Optional[str]:
        """Why this simulator cannot run `task`, or None when it can."""
        return None

    def prepare_task(self, task: Task) -> Task:
        """The task as this simulator will run it (e.g. with a scene record or start yaw it resolved).

        The runner calls it before `reset` and gives the agent the returned task's view; the default
        returns `task` unchanged.
        """
        return task

    def close(self) -> None:
        """Release resources."""


class Dataset(Component, abc.ABC):
    """A source of tasks (a task file, a generated benchmark, ...)."""

    @abc.abstractmethod
    def load(self) -> list[Task]:
        """All tasks, before the runner's filters."""


class Segmenter(Component, abc.ABC):
    """Image + text prompts -> masks, boxes, labels, scores."""

    # True: reads the simulator's ground truth (`observe_privileged`); every episode record of a run
    # with it says `privileged_perception: true`, and `avos-plugins` marks it
    privileged: ClassVar[bool] = False

    @abc.abstractmethod
    def segment(self, obs: Observation, prompts: Sequence[str]) -> Detections:
        """Detect the prompted classes in the observation (Detections carry no simulator ids)."""

    def observe_privileged(self, frame: Optional[Segmentation]) -> None:
        """The simulator's ground-truth frame of the view the next `segment` calls will be about.

        Called by the runner before each `Agent.act`, and only when ``privileged`` is True; None
        when the simulator has no such channel.
        """

    def vocabulary(self) -> list[str]:
        """Every class this segmenter can name (used by the free-prompt mode)."""
        return []


class LLM(Component, abc.ABC):
    """Answers typed queries (see `avos_core.queries`)."""

    @abc.abstractmethod
    def ask(self, query: Any, counters: Counter) -> Any:
        """The typed answer to `query`; increments call / re-ask / fallback counters in `counters`."""

    def check_ready(self) -> None:
        """Raise AvosError when the LLM cannot work (e.g. a missing API key), before any episode."""

    def close(self) -> None:
        """Release resources."""


class Memory:
    """The per-episode blackboard an agent's stages share.

    The core's fields (`CORE`) are always there. Any other field is one a stage of this agent
    declares in its ``publishes``: writing an undeclared name fails, and so does reading a declared
    one no stage has written yet, each naming the field and what the agent's stages publish. So
    what flows from stage to stage is written down, and a typo cannot pass for a missing value.
    """

    CORE: ClassVar[dict[str, str]] = {
        "task": "the episode's TaskView",
        "counters": "Counter of per-episode figures (results.jsonl `counters`)",
        "step": "steps taken so far (the Agent advances it after each plan)",
        "dump_dir": "a Path when the runner asks for visual dumps, else None",
        "candidates": "list[Candidate]: regions of this step's view that may be the target (the stop rule asks about them)",
    }

    def __init__(self, task: TaskView, publishes: Optional[dict[str, tuple[str, str]]] = None):
        # field -> (publishing stage, what it holds)
        object.__setattr__(self, "_fields", {**{k: ("core", v) for k, v in self.CORE.items()}, **(publishes or {})})
        self.task = task
        self.counters: Counter = Counter()
        self.step = 0
        self.dump_dir = None
        self.candidates: list = []

    def __setattr__(self, name: str, value: Any) -> None:
        if name not in self._fields:
            raise AvosError(f"a stage wrote memory.{name}, which no stage of this agent declares in `publishes`; "
                            f"declared: {', '.join(sorted(self._fields))}")
        object.__setattr__(self, name, value)

    def __getattr__(self, name: str) -> Any:  # only for names not set
        fields = self.__dict__.get("_fields", {})
        if name in fields:
            raise AttributeError(f"memory.{name} ({fields[name][1]}) is not set yet: {fields[name][0]} publishes it")
        raise AttributeError(f"memory has no field {name!r}; declared: {', '.join(sorted(fields))}")

    def __repr__(self) -> str:
        keys = ", ".join(k for k in vars(self) if k not in ("task", "counters", "_fields"))
        return f"Memory(task={self.task.id}, {keys})"


class Stage(Component):
    """Base of the three agent stages."""

    # what this stage leaves in the Memory for itself and later stages: field -> what it holds
    # (merged along the class hierarchy; see `Memory`)
    publishes: ClassVar[dict[str, str]] = {}
    # memory fields another stage of the agent must publish; checked when the agent is built
    needs: ClassVar[tuple[str, ...]] = ()

    @classmethod
    def published(cls) -> dict[str, str]:
        """Every field this stage class and its bases declare."""
        out: dict[str, str] = {}
        for klass in reversed(cls.__mro__):
            out.update(vars(klass).get("publishes", {}))
        return out

    @classmethod
    def needed(cls) -> list[str]:
        """Every field this stage class and its bases need."""
        return list(dict.fromkeys(n for klass in reversed(cls.__mro__) for n in vars(klass).get("needs", ())))

    def __init__(self, cfg: Any, llm: Optional[LLM] = None, segmenter: Optional[Segmenter] = None):
        super().__init__(cfg)
        self.llm = llm
        self.segmenter = segmenter

    def reset(self, task: TaskView, memory: Memory) -> None:
        """Start a new episode."""

    def finish(self, memory: Memory) -> None:
        """The episode ended; write dumps to ``memory.dump_dir`` when it is set."""


class Perceiver(Stage):
    """Turns observations into memory (semantic maps, occupancy, ...)."""

    name = "none"

    def perceive(self, obs: Observation, memory: Memory) -> None:
        """Update the memory from one observation (the registered ``none`` does nothing)."""


class Reasoner(Stage):
    """Turns memory into beliefs about where the target is (cognitive maps, scores, ...)."""

    name = "none"

    def reason(self, obs: Observation, memory: Memory) -> None:
        """Update beliefs in the memory (the registered ``none`` does nothing)."""


class Planner(Stage, abc.ABC):
    """Chooses the next action and whether the target is identified."""

    @abc.abstractmethod
    def plan(self, obs: Observation, memory: Memory) -> Decision:
        """The decision for this step; `Decision.target_identified` makes the agent stop."""


class SegmenterUse:
    """One agent's handle on the (shared) segmenter: forwards everything and counts this episode's
    `segment` calls, so an agent handed the privileged `gt` segmenter is marked as using ground-truth
    perception only when it asked it something (RE never does)."""

    def __init__(self, segmenter: Segmenter):
        self.segmenter = segmenter
        self.calls = 0

    def segment(self, obs: Observation, prompts: Sequence[str]) -> Detections:
        self.calls += 1
        return self.segmenter.segment(obs, prompts)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.segmenter, name)


class Agent:
    """Perceiver -> Reasoner -> Planner over one Memory per episode."""

    def __init__(self, name: str, perceiver: Perceiver, reasoner: Reasoner, planner: Planner):
        self.name = name
        self.perceiver, self.reasoner, self.planner = perceiver, reasoner, planner
        self.memory: Optional[Memory] = None
        stages = (("perceiver", perceiver), ("reasoner", reasoner), ("planner", planner))
        offered = set(Memory.CORE) | {f for _, s in stages for f in s.published()}
        for kind, stage in stages:  # a stage without what it builds on fails here, at start, not in an episode
            missing = [f for f in stage.needed() if f not in offered]
            if missing:
                raise AvosError(f"agent {name!r}: agent.{kind} {stage.name!r} needs memory.{', memory.'.join(missing)}, "
                                f"which no stage of this agent publishes (published: {', '.join(sorted(offered))})")

    def _privileged_segmenters(self) -> list[Segmenter]:
        out: list[Segmenter] = []
        for stage in (self.perceiver, self.reasoner, self.planner):
            seg = getattr(stage, "segmenter", None)
            if seg is not None and getattr(seg, "privileged", False) and all(seg is not s for s in out):
                out.append(seg)
        return out

    @property
    def privileged(self) -> bool:
        """Whether a stage was given a privileged segmenter (it then gets the ground-truth frames)."""
        return bool(self._privileged_segmenters())

    @property
    def used_privileged(self) -> bool:
        """Whether a privileged segmenter answered this episode (the result's `privileged_perception`)."""
        return any(getattr(s, "calls", 1) > 0 for s in self._privileged_segmenters())

    def observe_privileged(self, frame: Optional[Segmentation]) -> None:
        """Hand the simulator's ground-truth frame to the privileged segmenters only, never to a stage."""
        for seg in self._privileged_segmenters():
            seg.observe_privileged(frame)

    def reset(self, task: TaskView) -> Memory:
        if not isinstance(task, TaskView):
            raise TypeError("agents receive a TaskView, never a Task")
        declared: dict[str, tuple[str, str]] = {}
        for stage in (self.perceiver, self.reasoner, self.planner):
            for name, what in stage.published().items():
                owner = type(stage).__name__
                if name in declared and owner not in declared[name][0]:  # e.g. timings, kept by every stage
                    owner = f"{declared[name][0]} and {owner}"
                declared[name] = (owner, what)
        self.memory = Memory(task, declared)
        for seg in self._privileged_segmenters():
            if isinstance(seg, SegmenterUse):
                seg.calls = 0
        for stage in (self.perceiver, self.reasoner, self.planner):
            stage.reset(task, self.memory)
        return self.memory

    def finish(self) -> None:
        assert self.memory is not None
        for stage in (self.perceiver, self.reasoner, self.planner):
            stage.finish(self.memory)

    def act(self, obs: Observation) -> Decision:
        mem = self.memory
        assert mem is not None, "call reset() first"
        self.perceiver.perceive(obs, mem)
        self.reasoner.reason(obs, mem)
        decision = self.planner.plan(obs, mem)
        if decision.target_identified:
            decision.action = Action.STOP
        mem.step += 1
        return decision


@dataclass(frozen=True)
class Kind:
    """One kind of component: its base class, the hook that registers it and its config node."""

    name: str
    base: type
    hook: str  # the hookspec in avos_core.hookspecs
    path: str  # where a run's config names it (``agent.planner``)
    optional: bool = False  # a run may leave the node out (``~llm``)


# the one list of component kinds; registry, config validation, fingerprint and CLI all read it
KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("simulator", Simulator, "register_simulators", "simulator"),
    Kind("dataset", Dataset, "register_datasets", "dataset"),
    Kind("segmenter", Segmenter, "register_segmenters", "segmenter", optional=True),
    Kind("llm", LLM, "register_llms", "llm", optional=True),
    Kind("perceiver", Perceiver, "register_perceivers", "agent.perceiver"),
    Kind("reasoner", Reasoner, "register_reasoners", "agent.reasoner"),
    Kind("planner", Planner, "register_planners", "agent.planner"),
)}
