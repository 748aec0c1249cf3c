"""Everything a user can name is documented: hooks, components and their fields, config files,
CLI options, result fields and environment variables (docs/ is the reference, so it must be whole)."""
import dataclasses
import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

from avos_core import config, hookspecs, plugins
from avos_core.cli import AVOS_GROUPS, CONF_DIR, config_dirs
from avos_core.interfaces import KINDS
from avos_core.metrics import compute
from avos_core.types import EpisodeResult, StepRecord

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
ALL_DOCS = "\n".join(p.read_text() for p in sorted(DOCS.rglob("*.md")))
HEADING = re.compile(r"^(#{1,3})\s", re.M)


def doc(name: str) -> str:
    path = DOCS / name
    assert path.exists(), f"docs/{name} is missing"
    return path.read_text()


def section(text: str, heading: str) -> str | None:
    """The text under `heading` up to the next heading of the same or a higher level."""
    m = re.search(rf"^###\s+{re.escape(heading)}\s*$", text, re.M)
    if not m:
        return None
    nxt = HEADING.search(text, m.end())
    return text[m.end(): nxt.start() if nxt else len(text)]


def hook_names() -> list[str]:
    return [n for n, f in vars(hookspecs).items() if inspect.isfunction(f) and hasattr(f, "avos_spec")]


@pytest.mark.parametrize("hook", hook_names())
def test_every_hook_is_documented_with_its_signature(hook):
    sig = f"{hook}{inspect.signature(getattr(hookspecs, hook))}"
    assert f"`{sig}`" in doc("plugins.md"), f"docs/plugins.md must document the hook `{sig}`"


def builtin_components() -> list[tuple[str, str, type]]:
    plugins.load_plugins()
    out = []
    for kind in KINDS:
        for name in plugins.names(kind):
            cls = plugins.get(kind, name)
            if cls.__module__.startswith("avos_plugins."):
                out.append((kind, name, cls))
    return out


@pytest.mark.parametrize("kind, name, cls", builtin_components(), ids=lambda v: v if isinstance(v, str) else "")
def test_every_component_and_config_field_is_documented(kind, name, cls):
    heading = f"`{kind}` `{name}`"
    body = None
    for p in sorted(DOCS.rglob("*.md")):
        body = section(p.read_text(), heading)
        if body is not None:
            break
    assert body is not None, f"no docs section '### {heading}' for {cls.__module__}.{cls.__name__}"
    inherited = {f.name for f in dataclasses.fields(config.DatasetConfig)} if kind == "dataset" else set()
    missing = [f.name for f in dataclasses.fields(cls.Config)
               if f.name not in inherited | {"name"} and f"`{f.name}`" not in body]
    assert not missing, f"docs section '### {heading}' does not document field(s) {missing}"


def conf_files() -> list[str]:
    out = []
    for p in sorted(p for d in config_dirs() for p in d.glob("*/*.yaml")):
        group, opt = p.parent.name, p.stem
        out.append(f"+experiment={opt}" if group == "experiment" else f"{group}={opt}")
    return out


@pytest.mark.parametrize("choice", conf_files())
def test_every_config_file_is_documented(choice):
    mentioned = re.search(rf"(?<![\w/]){re.escape(choice)}(?![\w])", ALL_DOCS) is not None
    assert mentioned, f"{choice} is not mentioned in docs/"


def test_every_config_group_is_documented():
    text = doc("configuration.md")
    for group in AVOS_GROUPS:
        assert f"`{group}/`" in text, f"docs/configuration.md must describe the config group `{group}/`"


@pytest.mark.parametrize("cls", [config.RunnerConfig, config.DatasetConfig])
def test_runner_and_dataset_fields_are_documented(cls):
    text = doc("configuration.md")
    missing = [f.name for f in dataclasses.fields(cls) if f.name != "name" and f"`{f.name}`" not in text]
    assert not missing, f"docs/configuration.md does not document {cls.__name__} field(s) {missing}"


def cli_options() -> list[tuple[str, str]]:
    bindir = Path(sys.executable).parent
    out = []
    for cmd in ("avos-plugins", "avos-summarize", "avos-dataset", "avos-web"):
        exe = bindir / cmd
        helps = [subprocess.run([str(exe), "--help"], capture_output=True, text=True).stdout]
        usage = helps[0].split("\n\n")[0]  # subcommands appear as {a,b,c} in the usage paragraph
        sub = re.search(r"\{([a-z0-9_,-]+)\}", usage)
        for s in (sub.group(1).split(",") if sub else []):
            out.append((cmd, s))
            helps.append(subprocess.run([str(exe), s, "--help"], capture_output=True, text=True).stdout)
        for h in helps:
            out += [(cmd, o) for o in sorted(set(re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", h))) if o != "--help"]
    return sorted(set(out))


def test_cli_commands_exist():
    assert len(cli_options()) >= 3


@pytest.mark.parametrize("cmd, option", cli_options())
def test_every_cli_option_is_documented(cmd, option):
    text = doc("cli.md")
    assert f"`{cmd}`" in text, f"docs/cli.md must document the command `{cmd}`"
    assert f"`{option}" in text or f"`{cmd} {option}" in text, f"docs/cli.md must document `{cmd}` option `{option}`"


def test_every_result_field_is_documented():
    text = doc("results.md")
    for cls in (EpisodeResult, StepRecord):
        missing = [f.name for f in dataclasses.fields(cls) if f"`{f.name}`" not in text]
        assert not missing, f"docs/results.md does not document {cls.__name__} field(s) {missing}"
    m = compute([])
    keys = set(m) | set(m["groups"]["total"]) | {"agent", "wall_time_s", "groups", "by_category"}
    missing = sorted(k for k in keys if f"`{k}`" not in text)
    assert not missing, f"docs/results.md does not document metrics.json key(s) {missing}"


def env_vars() -> list[str]:
    found: set[str] = set()
    pats = [r"environ(?:\.get)?\(\s*[\"']([A-Z][A-Z0-9_]+)", r"environ\[\s*[\"']([A-Z][A-Z0-9_]+)",
            r"getenv\(\s*[\"']([A-Z][A-Z0-9_]+)", r"oc\.env:([A-Z][A-Z0-9_]+)"]
    files = list((ROOT / "avos_core").rglob("*.py")) + list((ROOT / "avos_nav").rglob("*.py")) + \
        list((ROOT / "plugins").rglob("*.py")) + [p for d in config_dirs() for p in d.rglob("*.yaml")]
    for p in files:
        text = p.read_text()
        for pat in pats:
            found |= set(re.findall(pat, text))
    return sorted(found)


@pytest.mark.parametrize("var", env_vars())
def test_every_environment_variable_is_documented(var):
    assert f"`{var}`" in ALL_DOCS, f"environment variable {var} is read by the code but not documented in docs/"


def api_signatures() -> list[str]:
    """What a plugin author codes against: every interface method, the data types with their
    fields, the shared stop rule and the most used library helpers, as `name(params) -> return`."""
    import avos_core.interfaces as I
    import avos_core.types as T
    from avos_core.identify import identify_target
    from avos_core.queries import Candidate
    from avos_nav.maps.grid import VoxelGrid
    from avos_nav.motion import action_toward, in_bounds_moves, predict
    from avos_nav.queries import candidate_from_detection

    def clean(text: str) -> str:
        return text.replace("'", "").replace("(self, ", "(").replace("(self)", "()")

    out = []
    for cls in (I.Simulator, I.Dataset, I.Segmenter, I.LLM, I.Stage, I.Perceiver, I.Reasoner, I.Planner, VoxelGrid):
        for name, f in vars(cls).items():
            if inspect.isfunction(f) and not name.startswith("_"):
                out.append(clean(f"{cls.__name__}.{name}{inspect.signature(f)}"))
    for cls in (T.Observation, T.TaskView, T.Decision, T.Detections, T.StepOutcome, T.Pose, T.Intrinsics, T.SceneInfo,
                Candidate):
        fields = ", ".join(f"{f.name}: {f.type}" for f in dataclasses.fields(cls))
        out.append(clean(f"{cls.__name__}({fields})"))
    for f in (identify_target, action_toward, in_bounds_moves, predict, candidate_from_detection):
        out.append(clean(f"{f.__name__}{inspect.signature(f)}"))
    return out


@pytest.mark.parametrize("sig", api_signatures())
def test_every_interface_signature_is_documented(sig):
    assert f"`{sig}`" in doc("plugins.md"), f"docs/plugins.md must list `{sig}` (section 'Signatures')"


def test_every_memory_field_a_builtin_stage_publishes_is_documented():
    text = doc("plugins.md")
    from avos_core.interfaces import Memory

    for name in Memory.CORE:
        assert f"`memory.{name}`" in text, f"docs/plugins.md must describe the core memory field `memory.{name}`"
    for kind, name, cls in builtin_components():
        if kind in ("perceiver", "reasoner", "planner"):
            for f in cls.published():
                assert f"`memory.{f}`" in text, f"docs/plugins.md must list `memory.{f}` ({kind} {name!r} publishes it)"
