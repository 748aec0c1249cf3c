"""The hooks a plugin can implement. Each register hook receives ``register(cls)``, where
``cls`` is a component class with a ``name`` and a ``Config`` dataclass."""
from pluggy import HookimplMarker, HookspecMarker

hookspec = HookspecMarker("avos")
hookimpl = HookimplMarker("avos")


@hookspec
def register_simulators(register):
    """Register Simulator classes (``simulator.name``)."""


@hookspec
def register_datasets(register):
    """Register Dataset classes (``dataset.name``)."""


@hookspec
def register_segmenters(register):
    """Register Segmenter classes (``segmenter.name``)."""


@hookspec
def register_llms(register):
    """Register LLM classes (``llm.name``)."""


@hookspec
def register_perceivers(register):
    """Register Perceiver classes (``agent.perceiver.name``)."""


@hookspec
def register_reasoners(register):
    """Register Reasoner classes (``agent.reasoner.name``)."""


@hookspec
def register_planners(register):
    """Register Planner classes (``agent.planner.name``)."""


@hookspec
def config_search_path():
    """Return a Hydra search-path entry (e.g. ``pkg://mypkg.conf``) holding config groups to add."""


@hookspec
def summarize_sweep(sweep_dir, runs):
    """Write extra summaries for a finished multirun; ``runs`` are the runs' metrics dicts."""


@hookspec
def episode_backends():
    """Return ``{name: Backend subclass}``: where episodes can run (``runner.backend``), besides ``local``."""
