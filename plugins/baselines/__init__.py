"""The paper's baselines (FBE, L3MVN, WMNav, STMR) and VLFM, composed from the shared interfaces.

All share the `baseline_map` perceiver (occupancy and optional class labels on a coarse voxel
grid) and stop through the target-identification query; see docs/baselines.md.
"""
from avos_core.hookspecs import hookimpl

from avos_plugins.baselines.common import MappingPerceiver
from avos_plugins.baselines.fbe import FBEPaperPlanner, FBEPlanner
from avos_plugins.baselines.l3mvn import L3MVNPlanner
from avos_plugins.baselines.stmr import STMRPlanner
from avos_plugins.baselines.vlfm import VLFMPlanner, VLFMValueReasoner
from avos_plugins.baselines.wmnav import CuriosityReasoner, WMNavPlanner


@hookimpl
def register_perceivers(register):
    register(MappingPerceiver)


@hookimpl
def register_reasoners(register):
    register(VLFMValueReasoner)
    register(CuriosityReasoner)


@hookimpl
def register_planners(register):
    for cls in (FBEPlanner, FBEPaperPlanner, L3MVNPlanner, WMNavPlanner, STMRPlanner, VLFMPlanner):
        register(cls)


@hookimpl
def summarize_sweep(sweep_dir, runs):
    from avos_plugins.baselines import table

    if table.is_main_table(runs):
        out = table.write(sweep_dir, runs)
        print(f"avos: main table written to {sweep_dir}/main_table.md (SR Kendall tau vs paper {out['tau']:.2f})")


@hookimpl
def config_search_path():
    return "pkg://avos_plugins.baselines.conf"  # this method's agent configs, prompts and experiments
