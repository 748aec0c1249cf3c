"""PRPSearcher per-step compute by stage and peak memory on the largest citysim scene (scene 4).

Rendering and LLM time are excluded: the stage timers wrap only the agent's own map and
planning work. Run: .venv/bin/python bench/bench_prpsearcher.py [--steps N]
"""
from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core, as the target says

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from avos_core import plugins  # noqa: E402
from avos_core.config import build, build_agent  # noqa: E402
from avos_core.images import write_png  # noqa: E402
from avos_core.types import Action, Pose, SceneInfo, Task  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

# citysim's scene 4 (420 x 240 m, 110 m of altitude): the largest scene record of CityAVOS
SCENE4 = SceneInfo("4", -120.0, 120.0, -210.0, 210.0, 0.0, 110.0, step_x=10.0, step_z=5.0, step_limit=40,
                   x_interval=5.0, z_interval=5.0, x_interval_s=1.0, z_interval_s=1.0)
STAGES = ("segment", "backproject", "semantic_update", "occupancy_update", "cognitive_map", "uncertainty_observe",
          "candidate_rewards", "dbscan")


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--agent", default="prpsearcher")
    args = ap.parse_args()
    plugins.load_plugins()
    cfg = OmegaConf.create({
        "simulator": {"name": "citysim", "threads": 1, "seed": 0},
        "segmenter": {"name": "gt"}, "llm": {"name": "offline"},
        "agent": OmegaConf.load(Path(__file__).resolve().parent.parent / "conf" / "agent" / "prpsearcher.yaml"),
    })
    sim = build("simulator", cfg.simulator, "simulator")
    llm = build("llm", cfg.llm, "llm")
    seg = build("segmenter", cfg.segmenter, "segmenter")
    agent = build_agent(cfg, llm, seg)
    start = Pose(0.0, -150.0, 25.0, 90.0, -20.0)
    with tempfile.TemporaryDirectory() as tmp:
        img = Path(tmp) / "target.png"
        write_png(img, np.full((48, 64, 3), (200, 40, 40), np.uint8))
        task = Task("bench", SCENE4, "hard", str(img), "a red car parked next to the wall", (40.0, 120.0, 1.0), start,
                    "vehicle", extras={"scene_seed": 0})
        t0 = time.perf_counter()
        obs = sim.reset(task)
        rss_sim = _rss_mb()
        mem = agent.reset(task.view())
        t_reset = time.perf_counter() - t0
        totals, cpu_totals, render = [], [], []
        for _ in range(args.steps):
            n_before = {k: len(v) for k, v in getattr(mem, "timings", {}).items()}
            decision = agent.act(obs)
            totals.append(sum(sum(v[n_before.get(k, 0):]) for k, v in mem.timings.items()))
            cpu_totals.append(sum(sum(v[n_before.get(k, 0):]) for k, v in mem.cpu_timings.items()))
            action = decision.action if decision.action is not Action.STOP else Action.TURN_LEFT
            t1 = time.perf_counter()
            obs = sim.step(action).observation
            render.append(time.perf_counter() - t1)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    maps_mb = (mem.semantic.nbytes + mem.occupancy.state.nbytes + mem.uncertainty.values.nbytes
               + mem.cognitive.recognised.nbytes) / 2 ** 20
    print(f"PRPSearcher on citysim scene 4 (240 x 420 x 110 m), {args.steps} steps, one core")
    print(f"  semantic grid {mem.semantic.grid.shape} ({mem.semantic.grid.n_cells / 1e6:.1f} M cells), "
          f"uncertainty grid {mem.uncertainty.grid.shape}, occupancy grid {mem.occupancy.grid.shape}")
    print(f"  reset (maps + E_s + attraction queries): {1000 * t_reset:.0f} ms")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (wall times suffer on a busy machine)")
    print(f"  {'stage':22s} {'wall median ms':>15s} {'p90':>8s} {'max':>8s} {'CPU median ms':>14s}")
    for s in STAGES:
        v = 1000 * np.array(mem.timings.get(s, [0.0]))
        c = 1000 * np.array(mem.cpu_timings.get(s, [0.0]))
        print(f"  {s:22s} {np.median(v):15.2f} {np.percentile(v, 90):8.2f} {v.max():8.2f} {np.median(c):14.2f}")
    tot, ctot = 1000 * np.array(totals), 1000 * np.array(cpu_totals)
    print(f"  {'total per step':22s} {np.median(tot):15.2f} {np.percentile(tot, 90):8.2f} {tot.max():8.2f} "
          f"{np.median(ctot):14.2f}   (target: median <= 20 ms) {'OK' if np.median(ctot) <= 20 else 'OVER'} (CPU)")
    print(f"  rendering (excluded)   {1000 * np.median(render):10.2f}")
    print(f"  peak memory (RSS, whole process incl. simulator and Open3D): {peak_mb:.0f} MB "
          f"(target <= 500 MB) {'OK' if peak_mb <= 500 else 'OVER'}")
    print(f"  of which: process after simulator reset {rss_sim:.0f} MB; agent growth to peak "
          f"{peak_mb - rss_sim:.0f} MB (its maps hold {maps_mb:.0f} MB)")
    print(f"  counters: " + ", ".join(f"{k}={v:g}" for k, v in sorted(mem.counters.items())))


if __name__ == "__main__":
    main()
