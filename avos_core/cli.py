"""Command-line entry points: ``avos`` (a Hydra app) and ``avos-plugins``."""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from avos_core.errors import AvosError

CONF_DIR = Path(__file__).resolve().parent.parent / "conf"
AVOS_GROUPS = ("simulator", "dataset", "agent", "segmenter", "llm", "experiment", "runner")


def _fail(msg: str, code: int = 2) -> None:
    print(f"avos: error: {msg}", file=sys.stderr)
    sys.exit(code)


def config_dirs() -> list[Path]:
    """conf/ plus the directories plugins add to Hydra's search path."""
    from importlib import resources

    from avos_core import plugins

    dirs = [CONF_DIR]
    for entry in plugins.search_paths():
        if entry.startswith("pkg://"):
            pkg = entry[len("pkg://"):].replace("/", ".")
            try:
                dirs.append(Path(str(resources.files(pkg))))
            except ModuleNotFoundError:
                continue
        elif entry.startswith("file://"):
            dirs.append(Path(entry[len("file://"):]))
    return dirs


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


def precompose(args: list[str]) -> None:
    """Compose once before Hydra runs, so a bad override fails on one line (single runs only)."""
    if any(a in ("-m", "--multirun") or a.startswith(("--help", "-h", "--hydra-help", "--info", "--cfg", "-c", "--shell"))
           for a in args):
        return
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    overrides = [a for a in args if not a.startswith("-") and not a.lstrip("+~").startswith(("hydra.", "hydra/"))]
    try:
        with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
            compose(config_name="config", overrides=overrides)
    except (HydraException, OmegaConfBaseException) as exc:
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip() and not ln.strip().startswith(("full_key", "object_type"))]
        _fail("; ".join(lines))


def _task(cfg: Any) -> Any:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    from avos_core import runner

    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    try:
        return runner.run(cfg, run_dir)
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
        check_overrides(sys.argv[1:])
        precompose(sys.argv[1:])
    except AvosError as exc:
        _fail(str(exc))
    app = hydra.main(version_base=None, config_path=str(CONF_DIR), config_name="config")(_task)
    try:
        app()
    except AvosError as exc:
        _fail(str(exc))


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
    except AvosError as exc:
        _fail(str(exc))
    if args.json:
        print(json.dumps([i.__dict__ for i in infos], indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title="avos plugins")
    for col in ("plugin", "distribution", "version", "registers", "status"):
        t.add_column(col)
    for i in infos:
        reg = "; ".join(f"{k}: {', '.join(v)}" for k, v in sorted(i.registers.items())) or "-"
        t.add_row(i.name, i.distribution, i.version, reg, f"[red]failed: {i.error}[/]" if i.error else "ok")
    Console().print(t)
    if any(i.error for i in infos):
        sys.exit(1)
