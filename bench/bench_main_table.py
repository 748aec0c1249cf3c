"""Wall time of the main table (`+experiment=main_table`) on N tasks, extrapolated to the 605 set.

    python bench/bench_main_table.py [--limit 40] [--workers 2] [--agents re,fbe,...] [ARGS...]
    python bench/bench_main_table.py --agent-only [--dataset citysim_mini] [--frames 20]

Runs each method of the experiment as one `avos agent=X` run with `runner.workers` (the
sweep runs them one after the other the same way), times each, then prints the wall time per
method, the sum, the extrapolation to 605 tasks (linear in the number of tasks: episodes are
independent) and SR / SPL / MSS / NE per method. Extra ARGS go to avos (e.g. `dataset.seed=3`). The task subset is the dataset's first N after its own ordering, so
difficulties are mixed like the full set only if the dataset interleaves them; the script
prints the difficulty mix it ran. The offline reasoner keeps its OCR readings on disk
(`llm.ocr_cache`), so a run after another on the same tasks reads less and is faster (its
results are the same); pass `llm.ocr_cache=false` to time every reading.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
FULL = 605


def experiment_agents() -> list[str]:
    import yaml

    data = yaml.safe_load((ROOT / "conf" / "experiment" / "main_table.yaml").read_text())
    return [a.strip() for a in str(data["hydra"]["sweeper"]["params"]["agent"]).split(",")]


def agent_only(agents: list[str], dataset: str, frames: int) -> None:
    """Per-step agent compute (perceive + reason + plan, LLM = offline) on frames rendered once.

    The frames come from a random walk in the largest scene of `dataset`; every agent sees the
    same frames, so the figures exclude rendering and compare the methods' own cost.
    """
    from hydra import compose, initialize_config_dir

    from avos_core import plugins
    from avos_core.config import build, build_agent
    from avos_nav.motion import in_bounds_moves

    plugins.load_plugins()
    with initialize_config_dir(version_base=None, config_dir=str(ROOT / "conf")):
        cfg = compose(config_name="config", overrides=[f"dataset={dataset}", "dataset.progress=false"])
    tasks = build("dataset", cfg.dataset, "dataset").load()
    task = max(tasks, key=lambda t: t.scene.area_m2)
    sim = build("simulator", cfg.simulator, "simulator")
    rng = __import__("numpy").random.default_rng(0)
    obs = [sim.reset(task)]
    for _ in range(frames - 1):
        moves = in_bounds_moves(obs[-1].pose, task.scene)
        obs.append(sim.step(moves[int(rng.integers(len(moves)))]).observation)
    print(f"agent-only step cost: scene {task.scene.scene_id} ({task.scene.area_m2:.0f} m^2), {frames} frames "
          f"at {obs[0].intrinsics.width}x{obs[0].intrinsics.height}, llm=offline, segmenter=gt")
    print(f"{'method':30s} {'median ms':>10s} {'p90 ms':>8s}")
    import numpy as np

    for agent_name in agents:
        with initialize_config_dir(version_base=None, config_dir=str(ROOT / "conf")):
            c = compose(config_name="config", overrides=[f"dataset={dataset}", f"agent={agent_name}"])
        llm = build("llm", c.llm, "llm")
        seg = build("segmenter", c.segmenter, "segmenter")
        agent = build_agent(c, llm, seg)
        agent.reset(task.view())
        times = []
        for o in obs:
            t0 = time.perf_counter()
            agent.act(o)
            times.append(1000 * (time.perf_counter() - t0))
        print(f"{agent_name:30s} {np.median(times):10.1f} {np.percentile(times, 90):8.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent-only", action="store_true", help="time only the agents' per-step compute on pre-rendered frames")
    ap.add_argument("--dataset", default="citysim_mini", help="dataset for --agent-only (default citysim_mini)")
    ap.add_argument("--frames", type=int, default=20, help="frames for --agent-only (default 20)")
    ap.add_argument("--limit", type=int, default=40, help="tasks per method (default 40)")
    ap.add_argument("--workers", type=int, default=2, help="runner.workers (default 2)")
    ap.add_argument("--agents", default="", help="comma-separated agents (default: the experiment's list)")
    ap.add_argument("--out", default="", help="output dir (default: a temporary dir)")
    args, extra = ap.parse_known_args()
    agents = [a for a in args.agents.split(",") if a] or experiment_agents()
    if args.agent_only:
        agent_only(agents, args.dataset, args.frames)
        return
    out = Path(args.out or tempfile.mkdtemp(prefix="avos_bench_main_"))
    env = dict(os.environ, LITELLM_LOCAL_MODEL_COST_MAP="True")
    print(f"main table bench: {args.limit} tasks per method, runner.workers={args.workers}, output {out}")
    print(f"{'method':30s} {'wall s':>8s} {'s/episode':>10s} {'SR':>6s} {'SPL':>6s} {'MSS':>6s} {'NE':>7s}")
    total, mix = 0.0, None
    for agent in agents:
        run_dir = out / agent
        cmd = [str(ROOT / ".venv" / "bin" / "avos"), f"agent={agent}", f"dataset.limit={args.limit}",
               f"runner.workers={args.workers}", "runner.progress=false", f"hydra.run.dir={run_dir}", *extra]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(f"{agent:30s} failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}")
            continue
        total += wall
        m = json.loads((run_dir / "metrics.json").read_text())
        t = m["groups"]["total"]
        mix = mix or {g: m["groups"][g]["n"] for g in ("easy", "medium", "hard")}
        print(f"{agent:30s} {wall:8.1f} {wall / max(1, m['n_episodes']):10.2f} {t['SR']:6.1f} {t['SPL']:6.1f} "
              f"{t['MSS']:6.1f} {t['NE']:7.1f}")
    print(f"difficulty mix of the subset: {mix}")
    print(f"total wall time: {total:.1f} s for {len(agents)} methods x {args.limit} tasks")
    print(f"extrapolated to {FULL} tasks per method: {total * FULL / args.limit / 60:.1f} min "
          f"(linear in tasks; start-up counted {FULL / args.limit:.0f}x, so this over-estimates); target 30 min")


if __name__ == "__main__":
    main()
