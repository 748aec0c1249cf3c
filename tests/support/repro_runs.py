"""`python repro_runs.py OUT AGENTS [OVERRIDES...]`: run each agent (comma-separated, in that
order) in this one process on a small citysim benchmark, into OUT/<agent>/, as a sweep does.

Used by the reproducibility tests: results must not depend on what ran before in the process.
"""
import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from rich.console import Console

from avos_core import plugins, runner
from avos_core.cli import CONF_DIR

SMALL = ["dataset=citysim_mini", "++dataset.limit=4", "++runner.progress=false", "++runner.step_limit=12",
         "++simulator.width=160", "++simulator.height=120"]


def main() -> None:
    out, agents, extra = Path(sys.argv[1]), sys.argv[2].split(","), sys.argv[3:]
    plugins.load_plugins()
    for agent in agents:
        GlobalHydra.instance().clear()
        with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
            cfg = compose("config", overrides=[f"agent={agent}", *SMALL, *extra])
        runner.run(cfg, out / agent, console=Console(stderr=True, quiet=True))


if __name__ == "__main__":  # worker processes re-import this file (spawn)
    main()
