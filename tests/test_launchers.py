"""Sweeps through Hydra's launchers: each member a job in its own process (joblib's workers,
submitit's local jobs, as SLURM jobs would be), the sweep summary written by the driver after
them; the shipped SLURM launcher config composes for the main table and the ablations."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from avos_core.cli import CONF_DIR

ROOT = Path(__file__).resolve().parent.parent
AVOS = str(Path(sys.executable).parent / "avos")
# the jobs load plugins through entry points (a plugin registered by hand does not reach them): citysim, small
TINY = ["dataset=citysim_mini", "dataset.limit=2", "runner.step_limit=4", "simulator.width=96", "simulator.height=72",
        "runner.progress=false"]


LAUNCHERS = {"joblib": "hydra_plugins.hydra_joblib_launcher", "submitit_local": "hydra_plugins.hydra_submitit_launcher"}


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory) -> dict[str, tuple[Path, subprocess.CompletedProcess]]:
    """One two-member sweep per launcher, both at once (each waits on its jobs)."""
    root = tmp_path_factory.mktemp("launchers")
    env = dict(os.environ)
    env.pop("AVOS_LOAD_PLUGINS", None)
    started = {}
    for launcher, module in LAUNCHERS.items():
        pytest.importorskip(module)
        sweep = root / launcher
        started[launcher] = (sweep, subprocess.Popen(
            [AVOS, "-m", f"hydra/launcher={launcher}", "agent=re,random_walk", *TINY, f"hydra.sweep.dir={sweep}"],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    out = {}
    for launcher, (sweep, p) in started.items():
        stdout, stderr = p.communicate(timeout=300)
        out[launcher] = (sweep, subprocess.CompletedProcess(p.args, p.returncode, stdout, stderr))
    return out


@pytest.mark.parametrize("launcher", list(LAUNCHERS))
def test_a_two_member_sweep_runs_as_jobs_and_is_summarised(sweeps, launcher):
    sweep, p = sweeps[launcher]
    assert p.returncode == 0, p.stderr[-3000:]
    runs = sorted(d for d in sweep.iterdir() if (d / ".hydra").is_dir())
    assert len(runs) == 2
    for d in runs:
        assert len((d / "results.jsonl").read_text().splitlines()) == 2 and (d / "metrics.json").exists()
    summary = json.loads((sweep / "summary.json").read_text())
    assert [r["label"] for r in summary["runs"]] == ["agent=re", "agent=random_walk"] and not summary["missing"]
    assert all(r["metrics"]["n_episodes"] == 2 for r in summary["runs"])
    assert "agent=random_walk" in (sweep / "summary.md").read_text()
    if launcher == "submitit_local":  # each member ran as a submitit job of its own, with its logs
        logs = list((sweep / ".submitit").rglob("*_log.out"))
        assert len(logs) == 2, logs


@pytest.mark.parametrize("experiment", ["main_table", "ablation_theta", "ablation_ee", "ablation_segmentation"])
def test_the_slurm_launcher_config_composes_for_the_paper_sweeps(experiment):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose("config", overrides=["hydra/launcher=slurm", f"+experiment={experiment}",
                                           "hydra.launcher.partition=cpu"], return_hydra_config=True)
    launcher = cfg.hydra.launcher
    assert launcher._target_ == "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
    assert launcher.partition == "cpu" and launcher.nodes == 1 and launcher.cpus_per_task >= 1
    assert cfg.hydra.sweeper.params, "the experiment is a sweep: one SLURM job per member"
