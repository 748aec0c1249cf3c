"""citysim: the embedded procedural city simulator (no Unreal Engine, no GPU). See docs/citysim.md.

Public API for other plugins' authors and tools: `avos_plugins.citysim.scenes` (SCENES, scene_info),
`avos_plugins.citysim.builder` (build_city), `avos_plugins.citysim.city` (City, CityObject, VOCABULARY),
`avos_plugins.citysim.render` (Renderer, target_image) and the registered simulator `citysim`.
"""
from avos_core.hookspecs import hookimpl


@hookimpl
def register_simulators(register):
    from avos_plugins.citysim.sim import CitySim

    register(CitySim)
