"""Config checks: one mechanism (`one_of` choices + a Config dataclass's `validate()`, run by
`avos_core.interfaces.check_choices`), applied when the run starts; no config error reaches an episode.

- every built-in component with checks: a bad value fails in `validate()` (what the runner calls
  before anything runs) with `InvalidConfig` on one line naming `<node>.<field>` and the valid values;
- every number of every built-in component (and of the runner, the dataset filters, `runner.ray`)
  has a range: NaN and -10**9 are refused;
- through the CLI: exit 2 before any episode, no run.json, no results.jsonl;
- an AST check that no `__init__` or `reset()` in a plugin raises on a condition made of config
  fields alone (such a check belongs in the Config's `validate()`).
"""
from __future__ import annotations

import ast
import builtins
import dataclasses
import pickle
import typing
from dataclasses import dataclass
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from avos_core import plugins
from avos_core.config import DatasetConfig, InvalidConfig, RunnerConfig, one_of, runner_config, validate
from avos_core.errors import AvosError
from avos_core.interfaces import KINDS, check_choices

from conftest import ROOT, run_avos

# (kind, node, the field the message must name); each row is one bad value of a built-in component
BAD = [
    ("simulator", {"name": "citysim", "width": 4}, "width"),
    ("simulator", {"name": "citysim", "height": 2}, "height"),
    ("simulator", {"name": "citysim", "clearance": -1.0}, "clearance"),
    ("simulator", {"name": "citysim", "frame_cache": -1}, "frame_cache"),
    ("simulator", {"name": "citysim", "min_target_pixels": 0}, "min_target_pixels"),
    ("simulator", {"name": "citysim", "renderer": "opengl"}, "renderer"),
    ("simulator", {"name": "airsim", "scene_frame": "ecef"}, "scene_frame"),
    ("simulator", {"name": "airsim", "yaw_units": "grads"}, "yaw_units"),
    ("simulator", {"name": "airsim", "yaw_units_by_file": {"tasks": "grads"}}, "yaw_units_by_file.tasks"),
    ("simulator", {"name": "airsim", "collisions": "bounce"}, "collisions"),
    ("simulator", {"name": "airsim", "visibility": "xray"}, "visibility"),
    ("simulator", {"name": "airsim", "api": "newest"}, "api"),
    ("simulator", {"name": "airsim", "target_segmentation_id": 0}, "target_segmentation_id"),
    ("simulator", {"name": "airsim", "background_rgb": [0, 0]}, "background_rgb"),
    ("simulator", {"name": "airsim", "reconnect_attempts": -1}, "reconnect_attempts"),
    ("simulator", {"name": "airsim", "timeout_s": 0.0}, "timeout_s"),
    ("simulator", {"name": "airsim", "connect_timeout_s": -1.0}, "connect_timeout_s"),
    ("simulator", {"name": "airsim", "scenes": {"5": {"x_min": 0}}}, "scenes.5"),
    ("simulator", {"name": "airsim", "scenes": {"5": {"x_min": 0, "x_max": 1, "y_min": 0, "y_max": 1, "z_min": 0,
                                                      "z_max": 1, "step_x": 1, "step_z": 1, "frame": "ecef"}}},
     "scenes.5.frame"),
    ("dataset", {"name": "citysim", "difficulty": "extreme"}, "difficulty"),
    ("dataset", {"name": "cityavos", "category": ["car", "shop"]}, "category"),
    ("dataset", {"name": "citysim", "limit": -1}, "limit"),
    ("dataset", {"name": "cityavos", "sample": -2}, "sample"),
    ("dataset", {"name": "citysim", "size": 5}, "size"),
    ("dataset", {"name": "citysim", "workers": 0}, "workers"),
    ("dataset", {"name": "cityavos", "subset": 100}, "subset"),
    ("dataset", {"name": "cityavos", "subset_from": "guess"}, "subset_from"),
    ("segmenter", {"name": "gt", "miss_far": 1.5}, "miss_far"),
    ("segmenter", {"name": "gt", "confusion_near": -0.1}, "confusion_near"),
    ("segmenter", {"name": "gt", "near_distance": 50.0, "far_distance": 40.0}, "far_distance"),
    ("llm", {"name": "offline", "target_crop": 0.0}, "target_crop"),
    ("llm", {"name": "offline", "default_action": "hover"}, "default_action"),
    ("llm", {"name": "litellm", "jpeg_quality": 0}, "jpeg_quality"),
    ("llm", {"name": "litellm", "cache": "sometimes"}, "cache"),
    ("llm", {"name": "litellm", "extra": {"api_key": "sk-secret"}}, "extra"),
    ("perceiver", {"name": "prpsearcher", "prompt_mode": "guess"}, "prompt_mode"),
    ("planner", {"name": "prpsearcher", "theta": -0.1}, "theta"),
    ("planner", {"name": "prpsearcher", "attenuation": "sideways"}, "attenuation"),
    ("planner", {"name": "prpsearcher", "fallback": "panic"}, "fallback"),
    ("perceiver", {"name": "baseline_map", "prompts": "all"}, "prompts"),
    ("perceiver", {"name": "baseline_map", "ray_columns": 0}, "ray_columns"),
    ("planner", {"name": "fbe_paper", "turn": "up"}, "turn"),
    ("planner", {"name": "fbe_paper", "vertical_prob": 1.5}, "vertical_prob"),
    ("planner", {"name": "stmr", "window": 3}, "window"),
    ("planner", {"name": "stmr", "window": 61}, "window"),
    ("planner", {"name": "stmr", "max_landmarks": -1}, "max_landmarks"),
    ("planner", {"name": "stmr", "revisit_window": -1}, "revisit_window"),
    ("planner", {"name": "stmr", "patience": -1}, "patience"),
    ("planner", {"name": "stmr", "visit_radius": -1.0}, "visit_radius"),
    ("reasoner", {"name": "wmnav_curiosity", "sectors": 7}, "sectors"),
    ("reasoner", {"name": "wmnav_curiosity", "rows": 9}, "rows"),
]


def _one_line(msg: str, path: str, field: str) -> None:
    assert "\n" not in msg, msg
    assert msg.startswith(f"invalid config {path}.{field}"), msg
    assert "; valid: " in msg and msg.split("; valid: ", 1)[1].strip(), msg


@pytest.mark.parametrize("kind, node, field", BAD, ids=[f"{n['name']}.{f}" for _, n, f in BAD])
def test_a_bad_value_fails_in_validate_naming_the_field_and_the_valid_values(kind, node, field):
    path = KINDS[kind].path
    with pytest.raises(InvalidConfig) as e:
        validate(kind, OmegaConf.create(node), path)
    _one_line(str(e.value), path, field)
    assert "sk-secret" not in str(e.value)  # a value that may be a secret is left out


def test_every_built_in_component_passes_its_checks_with_its_defaults():
    for kind, k in KINDS.items():
        for name in plugins.names(kind):
            validate(kind, {"name": name}, k.path)


def test_a_component_built_directly_runs_the_same_checks():
    from avos_plugins.baselines.fbe import FBEPaperConfig, FBEPaperPlanner
    from avos_plugins.gt_segmenter import GtConfig, GtSegmenter

    with pytest.raises(InvalidConfig, match=r"^invalid config segmenter.miss_far=1.5: a probability; valid: 0..1$"):
        GtSegmenter(GtConfig(miss_far=1.5))
    with pytest.raises(InvalidConfig, match=r"^invalid config agent.planner.turn='up'; valid: left, right$"):
        FBEPaperPlanner(FBEPaperConfig(turn="up"))


def test_runner_options_use_the_same_mechanism():
    for over, field in ((["runner.protocol=lenient"], "protocol"), (["runner.workers=0"], "workers"),
                        (["runner.concurrency=0"], "concurrency"), (["runner.max_fallback_share=2"], "max_fallback_share"),
                        (["runner.success_radius=0"], "success_radius"), (["runner.step_limit=0"], "step_limit")):
        with pytest.raises(InvalidConfig) as e:
            runner_config(OmegaConf.from_dotlist(over))
        _one_line(str(e.value), "runner", field)


# (kind, component, field) -> why that number has no range yet; one line each, keep it empty if you can
NO_RANGE: dict[tuple[str, str, str], str] = {}


def _number_fields(cls: type) -> list[tuple[str, type]]:
    """The int and float fields of a config dataclass (Optional ones too; bool is not int here)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        types = [t for t in typing.get_args(hint) if t is not type(None)] if typing.get_origin(hint) is typing.Union else [hint]
        if len(types) == 1 and types[0] in (int, float):
            out.append((f.name, types[0]))
    return out


def _built_in_configs() -> list[tuple[str, str, str, type]]:
    """(kind, component, node, Config) of every built-in component, the runner, the dataset filters and `runner.ray`."""
    from avos_plugins.ray_backend.backend import RayConfig

    plugins.load_plugins()
    out = [(kind, name, k.path, plugins.get(kind, name).Config) for kind, k in KINDS.items() for name in plugins.names(kind)
           if plugins.get(kind, name).__module__.startswith(("avos_plugins.", "avos_core."))]
    return out + [("runner", "runner", "runner", RunnerConfig), ("dataset", "filters", "dataset", DatasetConfig),
                  ("runner", "ray", "runner.ray", RayConfig)]


def test_every_number_of_every_built_in_component_has_a_range():
    configs = _built_in_configs()
    seen, accepted = set(), []
    for kind, name, where, cls in configs:
        for field, typ in _number_fields(cls):
            seen.add((kind, name, field))
            if (kind, name, field) in NO_RANGE:
                continue
            for bad in ([float("nan")] if typ is float else []) + [-10**9]:
                obj = cls()
                setattr(obj, field, bad)
                try:
                    check_choices(obj, where)
                except InvalidConfig as e:
                    assert e.field == field and str(e).startswith(f"invalid config {where}.{field}="), str(e)
                else:
                    accepted.append(f"{kind} {name}: {where}.{field}={bad}")
    assert not accepted, "add these to the Config's range table (check_ranges in its validate()): " + "; ".join(accepted)
    assert set(NO_RANGE) <= seen, f"NO_RANGE names fields that do not exist: {sorted(set(NO_RANGE) - seen)}"
    assert len(seen) > 150 and set(KINDS) <= {k for k, *_ in configs}, len(seen)  # the walk saw them all

def test_the_mechanism_runs_choices_then_every_validate_of_the_mro_base_first():
    calls = []

    @dataclass
    class Base:
        mode: str = one_of("a", ("a", "b"))
        n: int = 1

        def validate(self) -> None:
            calls.append("base")
            if self.n < 0:
                raise InvalidConfig("n", self.n, ">= 0")

    @dataclass
    class Sub(Base):
        m: int = 1

        def validate(self) -> None:  # no super() call: the base's checks run anyway
            calls.append("sub")
            if self.m > self.n:
                raise InvalidConfig("m", self.m, f"<= n ({self.n})", "at most n")

    check_choices(Sub(), "agent.planner")
    assert calls == ["base", "sub"]
    with pytest.raises(InvalidConfig, match=r"^invalid config agent.planner.n=-1; valid: >= 0$"):
        check_choices(Sub(n=-1, m=-2), "agent.planner")
    with pytest.raises(InvalidConfig, match=r"^invalid config x.m=3: at most n; valid: <= n \(1\)$"):
        check_choices(Sub(m=3), "x")
    calls.clear()
    with pytest.raises(InvalidConfig, match=r"^invalid config x.mode='c'; valid: a, b$"):
        check_choices(Sub(mode="c"), "x")
    assert calls == []  # the choices come first
    err = InvalidConfig("scenes.5", ..., "a mapping", "lacks step_z", "simulator")
    assert str(err) == "invalid config simulator.scenes.5: lacks step_z; valid: a mapping"
    back = pickle.loads(pickle.dumps(err))  # crosses worker processes intact
    assert str(back) == str(err) and back.field == "scenes.5" and isinstance(back, AvosError)


# -- through the CLI: exit 2 at start, nothing of the run written ---------------------------------

@pytest.mark.parametrize("args, needle", [
    # the checks that used to sit in reset(): the run exited 0 with the error in every episode
    (("agent=fbe_paper", "agent.planner.turn=up"), "invalid config agent.planner.turn='up'; valid: left, right"),
    (("agent=fbe_paper", "agent.planner.vertical_prob=2"), "invalid config agent.planner.vertical_prob=2.0"),
    (("agent=stmr", "agent.planner.window=3"), "invalid config agent.planner.window=3; valid: 4 to 60"),
    (("agent=stmr", "agent.planner.patience=-1"), "invalid config agent.planner.patience=-1"),
    (("simulator.clearance=-1",), "invalid config simulator.clearance=-1.0"),
    (("segmenter.miss_near=2",), "invalid config segmenter.miss_near=2.0"),
    (("llm.target_crop=0",), "invalid config llm.target_crop=0.0"),
    (("agent.planner.theta=-1",), "invalid config agent.planner.theta=-1.0"),
])
def test_cli_refuses_a_bad_value_with_exit_2_before_any_episode(tmp_path, args, needle):
    out = tmp_path / "run"
    p = run_avos(*args, f"hydra.run.dir={out}", timeout=120)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert needle in p.stderr, p.stderr
    assert not (out / "run.json").exists() and not (out / "results.jsonl").exists()


@pytest.mark.parametrize("args, needle", [
    (("agent=prpsearcher", "~segmenter"), "agent 'prpsearcher' needs a segmenter"),
    (("agent=prpsearcher", "~llm"), "agent 'prpsearcher' needs an llm"),
    (("agent=l3mvn", "~segmenter"), "agent.perceiver.segment is true but no segmenter is configured"),
    (("agent=l3mvn", "~llm"), "agent.perceiver.segment is true but no llm is configured"),
])
def test_a_stage_missing_what_it_needs_is_refused_at_start(boxes_tasks, tmp_path, args, needle):
    # these stages used to fail in every episode's reset(); what a stage is given is known when it is built
    out = tmp_path / "run"
    p = run_avos("simulator=boxes", "dataset=boxes_tasks", "runner.progress=false", *args, f"hydra.run.dir={out}",
                 tasks=boxes_tasks, timeout=120)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert needle in p.stderr, p.stderr
    assert not (out / "results.jsonl").exists()


# -- no config-value check left in a constructor or reset() ---------------------------------------

_BUILTINS = set(dir(builtins))


def _is_cfg(node: ast.AST) -> bool:
    """`cfg` or `self.cfg`."""
    if isinstance(node, ast.Name):
        return node.id == "cfg"
    return isinstance(node, ast.Attribute) and node.attr == "cfg" and isinstance(node.value, ast.Name) \
        and node.value.id == "self"


def _pure_config(test: ast.AST) -> bool:
    """Whether a condition is computed from config fields (and constants, builtins) alone: a condition
    that also reads what the stage was given (`segmenter is None`), a local or the environment
    (`unavailable()`, `self.dir.is_dir()`) is not a config-value check."""
    has_cfg, impure = False, False

    def walk(n: ast.AST) -> None:
        nonlocal has_cfg, impure
        if isinstance(n, ast.Attribute):
            root = n
            while isinstance(root, ast.Attribute) and not _is_cfg(root):
                root = root.value
            if _is_cfg(root):
                has_cfg = True
                return
        if isinstance(n, ast.Name):
            if _is_cfg(n):
                has_cfg = True
            elif not (n.id in _BUILTINS or n.id.isupper() or n.id.lstrip("_").isupper()):
                impure = True
            return
        if isinstance(n, ast.Call) and not (isinstance(n.func, ast.Name) and n.func.id in _BUILTINS):
            if not (isinstance(n.func, ast.Attribute) and _is_cfg_rooted(n.func)):
                impure = True
        for child in ast.iter_child_nodes(n):
            walk(child)

    walk(test)
    return has_cfg and not impure


def _is_cfg_rooted(n: ast.AST) -> bool:
    while isinstance(n, ast.Attribute):
        if _is_cfg(n):
            return True
        n = n.value
    return _is_cfg(n)


def config_checks_in_constructors(source: str, filename: str = "<src>") -> list[str]:
    """`file:line` of every raise in an `__init__` or `reset` whose enclosing conditions are all pure
    config conditions, or that raises InvalidConfig / an 'invalid config' message there."""
    tree = ast.parse(source, filename)
    found = []
    for cls in (n for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
        for fn in (n for n in cls.body if isinstance(n, ast.FunctionDef) and n.name in ("__init__", "reset")):
            parents = {c: p for p in ast.walk(fn) for c in ast.iter_child_nodes(p)}
            for r in (n for n in ast.walk(fn) if isinstance(n, ast.Raise)):
                tests, p = [], parents.get(r)
                while p is not None and p is not fn:
                    if isinstance(p, (ast.If, ast.While)):
                        tests.append(p.test)
                    p = parents.get(p)
                text = ast.get_source_segment(source, r) or ""
                pure = bool(tests) and all(_pure_config(t) for t in tests)  # reached on config values alone
                if pure or "InvalidConfig" in text or "invalid config" in text:
                    found.append(f"{filename}:{r.lineno} ({cls.name}.{fn.name})")
    return found


def _sources() -> list[Path]:
    roots = [ROOT / "plugins", ROOT / "avos_core", ROOT / "docs" / "examples", ROOT / "tests" / "support"]
    return sorted(p for r in roots for p in r.rglob("*.py") if "build" not in p.parts)


def test_no_constructor_or_reset_checks_a_config_value():
    found = [hit for p in _sources() for hit in config_checks_in_constructors(p.read_text(), str(p.relative_to(ROOT)))]
    assert not found, "move these checks into the Config dataclass's validate(): " + "; ".join(found)


def test_the_ast_check_sees_the_old_style():
    old = '''
class FBEPaperPlanner(BaselinePlanner):
    def reset(self, task, memory):
        super().reset(task, memory)
        if self.cfg.turn not in ("left", "right"):
            raise AvosError(f"invalid config agent.planner.turn={self.cfg.turn!r}; valid: left, right")
        if not 0.0 <= self.cfg.vertical_prob <= 1.0:
            raise AvosError("agent.planner.vertical_prob must lie in [0, 1]")

class GtSegmenter(Segmenter):
    def __init__(self, cfg):
        super().__init__(cfg)
        if cfg.far_distance <= cfg.near_distance and len(cfg.classes) > 0:
            raise AvosError("segmenter.far_distance must be greater than segmenter.near_distance")
        if cfg.renderer == "raster" and unavailable():
            raise AvosError("needs OpenGL")  # the environment: allowed
        if cfg.segment and segmenter is None:
            raise AvosError("needs a segmenter")  # what the stage is given: allowed
        if not self.dir.is_dir():
            raise AvosError("not a folder")  # the file system: allowed
        if cfg.prompt_mode == "free":
            if not vocab:
                raise AvosError("free needs a vocabulary")  # reached on a local too: allowed
            if cfg.min_classes < 0:
                raise AvosError("min_classes >= 0")
'''
    hits = config_checks_in_constructors(old)
    assert [h.split(":")[1].split(" ")[0] for h in hits] == ["6", "8", "14", "25"], hits


@pytest.mark.parametrize("stage, needs", [("perceiver", "memory.map"), ("reasoner", "memory.curiosity")])
def test_a_stage_without_what_it_builds_on_fails_at_start(boxes_tasks, tmp_path, stage, needs):
    out = tmp_path / "run"
    p = run_avos("simulator=boxes", "dataset=boxes_tasks", "agent=wmnav", f"~agent.{stage}", f"+agent.{stage}.name=none",
                 "runner.progress=false",
                 f"hydra.run.dir={out}", tasks=boxes_tasks)
    assert p.returncode == 2 and needs in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not (out / "results.jsonl").exists()
