"""Adds the config directories that avos plugins contribute (hook ``config_search_path``)."""
from hydra.core.config_search_path import ConfigSearchPath
from hydra.plugins.search_path_plugin import SearchPathPlugin


class AvosSearchPathPlugin(SearchPathPlugin):
    def manipulate_search_path(self, search_path: ConfigSearchPath) -> None:
        from avos_core import plugins

        for entry in plugins.search_paths():
            search_path.append(provider="avos-plugin", path=entry)
