"""The run fingerprint covers the fully merged config, defaults included, and the code that ran."""
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from avos_core import config, plugins
from avos_core.cli import CONF_DIR
from avos_plugins.offline_llm import OfflineConfig


def _fp(*overrides: str):
    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose("config", overrides=["dataset=citysim_mini", *overrides])
    return config.fingerprint(cfg)


def test_a_default_said_out_loud_is_the_same_config():
    assert _fp()[0] == _fp("++llm.identify_threshold=0.65", "++agent.planner.theta=0.1")[0]


def test_a_changed_default_in_code_changes_the_fingerprint_and_is_named(monkeypatch):
    fp, before = _fp()
    field = OfflineConfig.__dataclass_fields__["storey_height"]
    monkeypatch.setattr(field, "default", 3.0)
    fp2, after = _fp()
    assert fp2 != fp
    assert config.config_diff(before, after) == ["llm.storey_height: 3.5 != 3.0"]


def test_the_code_version_of_every_plugin_that_took_part_is_in_it(monkeypatch):
    fp, before = _fp()
    assert {"avos_core", "prpsearcher", "citysim", "offline_llm", "gt_segmenter"} <= set(before["code"])
    real = plugins.code_version
    monkeypatch.setattr(plugins, "code_version", lambda info: real(info) + ("x" if info.name == "prpsearcher" else ""))
    fp2, after = _fp()
    assert fp2 != fp and [d.split(":")[0] for d in config.config_diff(before, after)] == ["code.prpsearcher"]


def test_result_neutral_options_are_left_out():
    assert _fp()[0] == _fp("++runner.workers=2", "++dataset.limit=3", "++simulator.frame_cache=0")[0]
