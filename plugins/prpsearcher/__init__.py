"""PRPSearcher (paper section 4): perceiver, reasoner and planner registered as ``prpsearcher``."""
from avos_core.hookspecs import hookimpl

from avos_plugins.prpsearcher.perceiver import PRPPerceiver
from avos_plugins.prpsearcher.planner import PRPPlanner
from avos_plugins.prpsearcher.reasoner import PRPReasoner


@hookimpl
def register_perceivers(register):
    register(PRPPerceiver)


@hookimpl
def register_reasoners(register):
    register(PRPReasoner)


@hookimpl
def register_planners(register):
    register(PRPPlanner)


@hookimpl
def config_search_path():
    return "pkg://avos_plugins.prpsearcher.conf"  # this method's agent configs, prompts and experiments
