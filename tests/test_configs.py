"""Every YAML in conf/ composes and validates against its component's Config dataclass."""
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from avos_core import config, plugins
from avos_core.cli import AVOS_GROUPS, CONF_DIR, complete_overrides, config_dirs, group_options  # noqa: F401

from avos_core.config import COMPONENT_NODES  # noqa: E402


def options(group: str) -> list[str]:
    return group_options(group)  # conf/ and every plugin's config dir


def group_files() -> list[tuple[str, str]]:
    return [(g, o) for g in AVOS_GROUPS if g != "experiment" for o in options(g)]


def compose_cfg(overrides: list[str], hydra: bool = False):
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        return compose(config_name="config", overrides=overrides, return_hydra_config=hydra)


def validate_all(cfg) -> None:
    plugins.load_plugins()
    for kind, path in COMPONENT_NODES:
        node = OmegaConf.select(cfg, path)
        if node is not None:
            config.validate(kind, node, path)
    config.runner_config(cfg)


@pytest.fixture(autouse=True)
def env(monkeypatch, tmp_path):
    monkeypatch.setenv("AVOS_TEST_TASKS", str(tmp_path / "tasks.json"))
    monkeypatch.setenv("AVOS_CACHE", str(tmp_path / "cache"))


def test_the_default_config_composes():
    validate_all(compose_cfg([]))


@pytest.mark.parametrize("group, option", group_files())
def test_every_group_option_composes(group, option):
    cfg = compose_cfg([f"{'+' if group == 'ablation' else ''}{group}={option}"])  # ablation/ is not in the defaults list
    validate_all(cfg)


@pytest.mark.parametrize("name", options("experiment"))
def test_every_experiment_composes(name):
    path = next(d / "experiment" / f"{name}.yaml" for d in config_dirs() if (d / "experiment" / f"{name}.yaml").exists())
    assert path.read_text().lstrip().startswith("# @package _global_"), f"{path}: first line must be # @package _global_"
    cfg = compose_cfg([f"+experiment={name}"], hydra=True)
    validate_all(cfg)
    params = OmegaConf.to_container(cfg.hydra.sweeper.params) or {}
    first = []
    for key, value in params.items():
        choices = [v.strip() for v in str(value).split(",")]
        group = key.lstrip("+~")
        if group in AVOS_GROUPS:
            missing = [c for c in choices if c not in options(group)]
            assert not missing, f"{path}: hydra.sweeper.params.{key} names unknown option(s) {missing}"
        first.append(f"{key}={choices[0]}")
    if first:  # one member of the sweep, composed for real
        validate_all(compose_cfg([f"+experiment={name}", *first]))


def test_every_yaml_is_in_a_known_group():
    for p in (p for d in config_dirs() for p in d.glob("*/*.yaml")):
        assert p.parent.name in AVOS_GROUPS, f"{p}: config groups are {AVOS_GROUPS}"
