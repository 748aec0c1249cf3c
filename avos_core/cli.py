"""Command-line entry points: ``avos`` (a Hydra app) and ``avos-plugins``."""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from avos_core.errors import AvosError
from avos_core.interfaces import KINDS

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
# config groups: one per component node's top level (agent holds the three stages), plus these two
AVOS_GROUPS = tuple(dict.fromkeys([k.path.split(".")[0] for k in KINDS.values()] + ["experiment", "runner", "ablation"]))


def hydra_message(exc: BaseException) -> str:
    """Hydra's multi-line composition error as one line (options joined, search path dropped)."""
    out: list[str] = []
    opts: list[str] | None = None
    for ln in (x.strip() for x in str(exc).splitlines()):
        if not ln or ln.startswith(("full_key", "object_type")):
            continue
        if ln.startswith("Config search path"):
            break
        if ln.startswith("Available options in"):
            opts = []
            out.append(ln.replace("Available options in", "valid options in").rstrip(":") + ": ")
        elif opts is not None and " " not in ln:
            opts.append(ln)
            out[-1] = out[-1].split(": ")[0] + ": " + ", ".join(opts)
        else:
            opts = None
            out.append(ln)
    return "; ".join(out)


def _fail(msg: str, code: int = 2) -> None:
    if os.environ.get("AVOS_DEBUG") == "1" and sys.exc_info()[0] is not None:
        import traceback

        traceback.print_exc()
    print(f"avos: error: {msg}", file=sys.stderr)
    sys.exit(code)


def config_dirs() -> list[Path]:
    """conf/ plus the directories plugins add to Hydra's search path."""
    from avos_core import plugins

    found = (plugins.search_path_dir(entry) for entry in plugins.search_paths())
    return [CONF_DIR] + [d for d in found if d is not None]


def group_options(group: str) -> list[str]:
    opts: set[str] = set()
    for d in config_dirs():
        g = d / group
        if g.is_dir():
            opts |= {p.stem for p in g.glob("*.yaml")}
    return sorted(opts)


def check_overrides(args: list[str]) -> None:
    """Fail on one line when an override picks a config option that does not exist."""
    for arg in args:
        if arg.startswith("-") or "=" not in arg:
            continue
        key, _, value = arg.partition("=")
        key = key.lstrip("+~")
        if key not in AVOS_GROUPS or value.startswith(("choice(", "range(", "glob(")):
            continue
        valid = group_options(key)
        for v in value.split(","):
            v = v.strip()
            if v and v != "null" and v not in valid:
                _fail(f"unknown option {key}={v}; valid {key} options: {', '.join(valid) or '(none)'}")


def _hydra_options() -> dict[str, Any]:
    from hydra._internal.utils import get_args_parser

    return {o: a for a in get_args_parser()._actions for o in a.option_strings}


def override_positions(args: list[str]) -> list[int]:
    """Indices of the overrides in `args`: what Hydra's parser leaves after its options and their
    values (`--cfg job`: `job` is no override)."""
    opts = _hydra_options()
    out, i = [], 0
    while i < len(args):
        act = opts.get(args[i])
        if act is not None:
            takes = act.nargs is None or (act.nargs == "?" and i + 1 < len(args) and args[i + 1] in (act.choices or ()))
            i += 2 if takes else 1
            continue
        if not args[i].startswith("-"):
            out.append(i)
        i += 1
    return out


def overrides_of(args: list[str]) -> list[str]:
    return [args[i] for i in override_positions(args)]


def fix_info(args: list[str]) -> list[str]:
    """`--info key=v` means `--info all key=v`: Hydra's parser would take the override as --info's value."""
    choices = _hydra_options()["--info"].choices or ()
    out = []
    for i, a in enumerate(args):
        out.append(a)
        if a in ("--info", "-i") and i + 1 < len(args) and not args[i + 1].startswith("-") and args[i + 1] not in choices:
            out.append("all")
    return out


COMPONENT_NODES = {k.path: k.name for k in KINDS.values()}  # config node path -> component kind


def _compose(overrides: list[str], with_hydra: bool = False) -> Any:
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        return compose(config_name="config", overrides=overrides, return_hydra_config=with_hydra)


def complete_overrides(args: list[str]) -> list[str]:
    """Let `node.field=v` set any documented field of a component, also one its YAML omits.

    Such an override becomes `++node.field=v`; a field the component's Config does not have
    fails on one line listing the valid fields.
    """
    import dataclasses

    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from avos_core import config, plugins

    def plain(a: str) -> bool:
        return "=" in a and not a.startswith(("-", "+", "~", "hydra.", "hydra/")) and "." in a.partition("=")[0]

    pos = set(override_positions(args))
    if not any(plain(args[i]) for i in pos):
        return args
    base = [args[i] for i in sorted(pos) if not plain(args[i]) and not args[i].lstrip("+~").startswith(("hydra.", "hydra/"))]
    # a sweep's first choice stands for the sweep: the check is about key names, not values
    base = [a.split(",")[0] if a.partition("=")[0].lstrip("+~") in AVOS_GROUPS else a for a in base]
    try:
        cfg = _compose(base)
    except (HydraException, OmegaConfBaseException):
        return args  # precompose reports the real problem
    out = []
    for i, a in enumerate(args):
        key = a.partition("=")[0]
        node_path, _, leaf = key.rpartition(".")
        if i not in pos or not plain(a) or node_path not in COMPONENT_NODES or OmegaConf.select(cfg, key, default=None) is not None \
                or leaf in (OmegaConf.select(cfg, node_path, default=None) or {}):
            out.append(a)
            continue
        node = OmegaConf.select(cfg, node_path)
        name = node.get("name") if node is not None else None
        if not name:
            out.append(a)
            continue
        cls = plugins.get(COMPONENT_NODES[node_path], str(name))
        fields = [f.name for f in dataclasses.fields(config._with_name(cls.Config, cls.name))]
        if leaf not in fields:
            _fail(f"unknown key {key}; valid keys of {COMPONENT_NODES[node_path]} {name!r}: {', '.join(fields)}")
        out.append("++" + a)
    return out


NO_RUN = ("--help", "-h", "--hydra-help", "--version", "--info", "-i", "--cfg", "-c", "--shell-completion", "-sc")


def _flag(a: str) -> str:
    return a.partition("=")[0]


def precompose(args: list[str]) -> None:
    """Compose once before Hydra runs, so a bad override fails on one line (single runs, --cfg and
    --info), and check that a run can write its run dir."""
    flags = {_flag(a) for a in args if a.startswith("-")}
    if flags & {"-m", "--multirun"}:
        sweep_dir = [a.partition("=")[2] for a in overrides_of(args) if a.partition("=")[0].lstrip("+") == "hydra.sweep.dir"]
        if sweep_dir and not flags & set(NO_RUN):
            check_run_dir(sweep_dir[-1], "sweep dir")
        return
    if flags & {"--help", "-h", "--hydra-help", "--version", "--shell-completion", "-sc"}:
        return
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        cfg = _compose(overrides_of(args), with_hydra=True)
    except (HydraException, OmegaConfBaseException) as exc:
        _fail(hydra_message(exc))
    if not flags & set(NO_RUN):
        check_run_dir(str(OmegaConf.to_container(cfg.hydra.run, resolve=False)["dir"]))


def check_run_dir(path: str, what: str = "run dir") -> None:
    """Fail on one line when the run dir cannot be created or written (Hydra would print a traceback)."""
    import tempfile

    static = path.split("${", 1)[0]
    d = Path(path if static == path else (static.rpartition("/")[0] or "."))
    try:
        d.mkdir(parents=True, exist_ok=True)  # Hydra creates it next anyway
        with tempfile.TemporaryFile(dir=d):
            pass
    except OSError as exc:
        where = "" if str(d) == path else f"{d}: "
        _fail(f"cannot write {what} {path}: {where}{exc.strerror or exc}")


_EXIT_CODES: list[int] = []  # set by runs that finished with errored episodes (also sweep members)


def _task(cfg: Any) -> Any:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from avos_core import runner

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    try:
        result = runner.run(cfg, run_dir)
        if result.get("incomplete") and hc.mode != RunMode.MULTIRUN:
            sys.exit(3)  # stopped early (budget, max_episode_errors): resumable, but not a finished run
        if result.get("n_errors"):
            # an errored episode is scored as a failure, but the run did not measure what it was asked to
            _EXIT_CODES.append(4)
        return result
    except AvosError as exc:
        if hc.mode == RunMode.MULTIRUN:
            # one failing sweep member must not stop the others; the sweep summary lists it as missing
            (run_dir / "error.txt").write_text(str(exc) + "\n")
            print(f"avos: error in {run_dir}: {exc}", file=sys.stderr)
            return None
        _fail(str(exc))


def main() -> None:
    """``avos``: compose an experiment from conf/ and run it (see docs/cli.md)."""
    import hydra

    from avos_core import config, plugins

    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    try:
        plugins.load_plugins()
        config.store_schemas()
        sys.argv[1:] = fix_info(sys.argv[1:])
        check_overrides(sys.argv[1:])
        sys.argv[1:] = complete_overrides(sys.argv[1:])
        precompose(sys.argv[1:])
    except AvosError as exc:
        _fail(str(exc))
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    app = hydra.main(version_base=None, config_path=str(CONF_DIR), config_name="config")(_task)
    try:
        app()
    except AvosError as exc:
        _fail(str(exc))
    except (HydraException, OmegaConfBaseException) as exc:
        _fail(hydra_message(exc))
    if _EXIT_CODES:
        sys.exit(max(_EXIT_CODES))


def plugins_main() -> None:
    """``avos-plugins``: list discovered plugins, their versions and what each registers."""
    import argparse
    import json

    from avos_core import plugins

    ap = argparse.ArgumentParser(prog="avos-plugins", description=plugins_main.__doc__)
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args()
    try:
        infos = plugins.plugins()
        for name, entry in plugins.search_paths_by_plugin():  # a typo there would silently drop the plugin's configs
            info = next(i for i in infos if i.name == name)
            if plugins.search_path_dir(entry) is None and not info.error:
                info.error = f"config_search_path {entry!r} names no directory"
    except AvosError as exc:
        _fail(str(exc))
    if args.json:
        print(json.dumps([i.__dict__ for i in infos], indent=2))
        sys.exit(1 if any(i.error for i in infos) else 0)
    from rich.console import Console
    from rich.table import Table

    t = Table(title="avos plugins")
    for col in ("plugin", "distribution", "version", "registers", "status"):
        t.add_column(col)
    for i in infos:
        reg = plugins.registers_text(i) or "-"
        t.add_row(i.name, i.distribution, i.version, reg, f"[red]failed: {i.error}[/]" if i.error else "ok")
    Console().print(t)
    if any(i.error for i in infos):
        sys.exit(1)
