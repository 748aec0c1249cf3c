"""The citysim benchmark: the generator (`generate`), its task-mix plan (`plan`) and the cached
dataset ``citysim``. Registered through its own entry point (``citysim_benchmark``)."""
from avos_core.hookspecs import hookimpl


@hookimpl
def register_datasets(register):
    from avos_plugins.citysim.benchmark.dataset import CitysimDataset

    register(CitysimDataset)
