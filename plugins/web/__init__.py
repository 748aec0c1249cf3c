"""The web app: fly a task yourself in the browser (the `human` planner, the paper's Human
baseline) and replay recorded episodes (`avos-web`). See docs/web.md."""
from __future__ import annotations

from avos_core.hookspecs import hookimpl


@hookimpl
def register_planners(register):
    from avos_plugins.web.human import HumanPlanner

    register(HumanPlanner)


@hookimpl
def config_search_path():
    return "pkg://avos_plugins.web.conf"  # conf/agent/human.yaml
