"""Config dataclasses of the core, validation of component nodes, and building components.

A config node names its component (``name: citysim``); the rest of the node is validated
against that component's ``Config`` dataclass, so an unknown key or a wrong type fails with
a message naming the key; then the config checks run (`one_of` choices and the dataclass's
``validate()`` methods, see `avos_core.interfaces.check_choices`), so a bad value fails before
any episode with ``invalid config <where>.<field>=<value>: <why>; valid: <...>``. Every
registered dataclass is also stored in Hydra's ConfigStore under ``schema/<kind>/<name>``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import DictConfig, ListConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from avos_core import plugins
from avos_core.errors import AvosError, InvalidConfig  # InvalidConfig: what a Config's validate() raises
from avos_core.interfaces import KINDS, LLM, Agent, Segmenter, SegmenterUse, Stage, check_choices

PROTOCOLS = ("strict", "reference")


def one_of(default: Any, choices: Any, *, affects_results: bool = True) -> Any:
    """A dataclass field whose value must be one of `choices` (the choice rule of the config checks:
    checked with the node's other checks when the run starts, and by every component's constructor)."""
    return field(default=default, metadata={"choices": tuple(choices), "affects_results": affects_results})


POSITIVE = 1e-12  # the low bound of `check_ranges` for a value that must be above 0
# the `check_ranges` range of a timeout: finite, since a socket's timeout overflows on inf
TIMEOUT = (POSITIVE, 86400, "> 0 and <= 86400 (seconds)")


def check_ranges(cfg: Any, ranges: dict[str, tuple[Any, ...]]) -> None:
    """For a Config's ``validate()``: the first field of `ranges` outside its inclusive (low, high)
    (high None: no upper bound) raises `InvalidConfig` with the range's text (``"> 0 metres"``) and,
    when the range has a fourth entry, that reason (``(0, 1, "0..1", "a probability")``); NaN lies
    outside every range; a field set to None (its "off" or "the default") passes."""
    for name, (low, high, valid, *why) in ranges.items():
        v = getattr(cfg, name)
        if v is not None and not (v >= low and (high is None or v <= high)):
            raise InvalidConfig(name, v, valid, *why)


def result_neutral(default: Any = dataclasses.MISSING, *, default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field that does not change results (excluded from the run fingerprint)."""
    meta = {"affects_results": False}
    if default_factory is not dataclasses.MISSING:
        return field(default_factory=default_factory, metadata=meta)
    return field(default=default, metadata=meta)


@dataclass
class RunnerConfig:
    """How episodes are run and judged."""

    protocol: str = one_of("strict", PROTOCOLS)  # strict: the paper's rule; reference: the released code's early stop
    success_radius: float = 20.0  # metres from the target for a success
    step_limit: Optional[int] = None  # None: the scene record's step limit (CityAVOS: 40)
    workers: int = result_neutral(1)  # episodes run in this many processes
    concurrency: int = result_neutral(1)  # episodes run at once inside one worker (threads)
    progress: bool = result_neutral(True)  # show the progress bar
    save_trace: bool = result_neutral(True)  # store the per-step trace in results.jsonl
    dump_visuals: bool = result_neutral(False)  # ask stages to write per-episode PNG / PLY dumps
    max_episode_errors: Optional[int] = result_neutral(None)  # stop the run after this many errors
    retry_errors: bool = result_neutral(False)  # on resume, run errored episodes again
    # an episode in which more than this share of the LLM answers were fallbacks is an error, not a
    # result (a failing endpoint must not pass for a weak method); None: never
    max_fallback_share: Optional[float] = 0.5
    backend: str = result_neutral("local")  # where episodes run: local (process pool) or a plugin's (ray); checked at start
    ray: dict[str, Any] = result_neutral(default_factory=dict)  # options of the ray backend (plugins/ray_backend)

    def validate(self) -> None:
        check_ranges(self, {
            "success_radius": (POSITIVE, None, "> 0 (metres)"),
            "step_limit": (1, None, ">= 1 or null (the scene record's)"),
            "workers": (1, None, ">= 1"), "concurrency": (1, None, ">= 1"),
            "max_episode_errors": (1, None, ">= 1 or null (never stop)"),
            "max_fallback_share": (0, 1, "0..1 or null")})


@dataclass
class DatasetConfig:
    """Filters every dataset accepts; a dataset's own Config subclasses this."""

    name: str = ""
    limit: Optional[int] = result_neutral(None)  # keep the first N tasks after the other filters
    difficulty: Any = result_neutral(default_factory=list)  # easy / medium / hard: one value or a list
    category: Any = result_neutral(default_factory=list)  # building, vehicle, shop, ...: one value or a list
    scene: Any = result_neutral(default_factory=list)  # scene ids: one value or a list
    ids: Any = result_neutral(default_factory=list)  # explicit task ids: one value or a list
    sample: Optional[int] = result_neutral(None)  # draw N tasks at random after the filters, stratified by difficulty
    sample_seed: int = result_neutral(0)  # the seed of that draw

    def validate(self) -> None:  # the filters that need no task; the rest are checked on the tasks
        from avos_core.types import CATEGORIES, DIFFICULTIES

        for key, valid in (("difficulty", DIFFICULTIES), ("category", CATEGORIES)):
            bad = sorted(set(as_list(getattr(self, key))) - set(valid))
            if bad:
                raise InvalidConfig(key, bad, f"{', '.join(valid)} (one value or a list)")
        check_ranges(self, {"limit": (0, None, ">= 0 or null"), "sample": (0, None, ">= 0 or null"),
                            "sample_seed": (0, None, ">= 0")})


def _with_name(cls: type, name: str) -> type:
    if any(f.name == "name" for f in dataclasses.fields(cls)):
        return cls
    return dataclasses.make_dataclass(cls.__name__, [("name", str, field(default=name))], bases=(cls,))


def validate(kind: str, node: Any, where: str) -> tuple[type, Any]:
    """The component class named by `node` and its config as a validated dataclass instance."""
    if isinstance(node, (DictConfig, dict)):
        data = OmegaConf.to_container(node, resolve=True) if isinstance(node, DictConfig) else dict(node)
    else:
        raise AvosError(f"config {where} must be a mapping with a `name`, got {node!r}")
    name = data.get("name")
    if not name:
        raise AvosError(f"config {where}.name is missing; valid: {', '.join(plugins.names(kind))}")
    cls = plugins.get(kind, str(name))
    schema = _with_name(cls.Config, cls.name)
    try:
        merged = OmegaConf.merge(OmegaConf.structured(schema), data)
        obj = OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None) or getattr(exc, "key", None) or "?"
        valid = ", ".join(f.name for f in dataclasses.fields(schema))
        msg = str(exc).splitlines()[0]
        raise AvosError(f"invalid config {where}.{key}: {msg} (valid keys of {kind} {name!r}: {valid})") from None
    check_choices(obj, where)
    return cls, obj


def build(kind: str, node: Any, where: str, **deps: Any) -> Any:
    cls, cfg = validate(kind, node, where)
    return cls(cfg, **deps) if deps else cls(cfg)


def build_agent(cfg: DictConfig, llm: Optional[LLM], segmenter: Optional[Segmenter]) -> Agent:
    agent_cfg = cfg.agent
    for stage in ("perceiver", "reasoner", "planner"):
        if stage not in agent_cfg:
            raise AvosError(f"config agent.{stage} is missing (use `name: none` for a stage the agent does not need)")
    extra = sorted(set(agent_cfg) - {"name", "perceiver", "reasoner", "planner"})
    if extra:
        # an option put one level off (agent.llm.x for llm.x) would otherwise be ignored in silence
        raise AvosError(f"invalid config agent.{extra[0]}: not an agent key (valid keys: name, perceiver, reasoner, planner)")
    use = SegmenterUse(segmenter) if segmenter is not None else None  # one per agent: its calls are its own
    stages: list[Stage] = [
        build(stage, agent_cfg[stage], f"agent.{stage}", llm=llm, segmenter=use)
        for stage in ("perceiver", "reasoner", "planner")
    ]
    return Agent(str(agent_cfg.get("name", "agent")), *stages)


def runner_config(cfg: DictConfig) -> RunnerConfig:
    try:
        merged = OmegaConf.merge(OmegaConf.structured(RunnerConfig), cfg.get("runner", {}))
        rc = OmegaConf.to_object(merged)
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None) or "?"
        valid = ", ".join(f.name for f in dataclasses.fields(RunnerConfig))
        raise AvosError(f"invalid config runner.{key}: {str(exc).splitlines()[0]} (valid keys: {valid})") from None
    check_choices(rc, "runner")
    return rc


COMPONENT_NODES = tuple((k.name, k.path) for k in KINDS.values())  # (kind, config node path)


def _affecting(obj: Any) -> dict[str, Any]:
    """The fields of a validated config dataclass that can change results, defaults included."""
    return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.metadata.get("affects_results", True)}


def _plain(v: Any) -> Any:
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return {f.name: _plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def fingerprint(cfg: DictConfig) -> tuple[str, dict[str, Any]]:
    """A hash of everything that can change an episode's result: every component's fully merged,
    validated config (defaults included, result-neutral fields left out), the runner's, and the
    code version of every plugin that took part (see `plugins.code_version`).

    Defaults come from the Config dataclasses, so setting an option to its default changes nothing,
    while a changed default in code or YAML does.
    """
    data: dict[str, Any] = {"runner": _affecting(runner_config(cfg))}
    code: dict[str, str] = {"avos_core": plugins.core_version()}
    for kind, path in COMPONENT_NODES:
        node = OmegaConf.select(cfg, path)
        if node is None:
            data[path] = None
            continue
        cls, obj = validate(kind, node, path)
        data[path] = _affecting(obj)
        owner = plugins.owner(kind, cls.name)
        code[owner.name] = plugins.code_version(owner)
    data["agent.name"] = str(OmegaConf.select(cfg, "agent.name", default="agent"))
    known = {"hydra", "runner", "agent"} | {path.split(".")[0] for _, path in COMPONENT_NODES}
    for key in sorted(k for k in cfg if k not in known):  # anything else an experiment adds is kept as given
        data[str(key)] = OmegaConf.to_container(cfg[key], resolve=True) if OmegaConf.is_config(cfg[key]) else cfg[key]
    data["code"] = dict(sorted(code.items()))
    blob = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16], data


def config_diff(old: Any, new: Any, prefix: str = "") -> list[str]:
    """`key: old != new` for every leaf that differs between two fingerprinted configs."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for k in sorted(set(old) | set(new), key=str):
            key = f"{prefix}.{k}" if prefix else str(k)
            if k not in old:
                out.append(f"{key}: (absent) != {new[k]!r}")
            elif k not in new:
                out.append(f"{key}: {old[k]!r} != (absent)")
            else:
                out += config_diff(old[k], new[k], key)
        return out
    return [] if old == new else [f"{prefix}: {old!r} != {new!r}"]


def store_schemas() -> None:
    """Put every registered component's Config dataclass into Hydra's ConfigStore."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(group="schema", name="runner", node=RunnerConfig)
    for kind in KINDS:
        for name in plugins.names(kind):
            cls = plugins.get(kind, name)
            cs.store(group=f"schema/{kind}", name=name, node=_with_name(cls.Config, cls.name))


def as_list(value: Any) -> list[str]:
    if value is None:
        return []
    if isinstance(value, (list, tuple, ListConfig)):
        return [str(v) for v in value]
    return [str(value)]
