"""AirSim / EmbodiedCity simulator adapter: the paper's own simulator, reached over msgpack-rpc."""
from avos_core.hookspecs import hookimpl

from avos_plugins.airsim.simulator import AirSimConfig, AirSimError, AirSimSimulator

__all__ = ["AirSimConfig", "AirSimError", "AirSimSimulator"]


@hookimpl
def register_simulators(register):
    register(AirSimSimulator)
