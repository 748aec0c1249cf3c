"""`runner.backend=ray`: episodes on a Ray cluster (or a local Ray started for the run).

Each Ray worker is an actor holding what a local pool process holds (a simulator and an agent
per `runner.concurrency` slot); the driver hands out batches, gets the records back and is the
only writer of the run dir. Ray itself is optional (`pip install 'avos[ray]'`): this plugin loads
without it and says so on one line when a run asks for it. See docs/scaling.md.
"""
from avos_core.hookspecs import hookimpl


@hookimpl
def episode_backends():
    from avos_plugins.ray_backend.backend import RayBackend

    return {"ray": RayBackend}
