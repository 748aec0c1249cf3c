"""Wall time of the main table (`+experiment=main_table`) and of `make run`, with both citysim renderers,
extrapolated to the 605 set: the speed issue's table.

    python bench/bench_main_table.py [--tasks 20] [--workers 2] [--renderers raster,raycast] [--frames 30]
                                     [--agents re,fbe,...] [ARGS...]
    python bench/bench_main_table.py --agent-only [--dataset citysim_mini] [--frames 20]

For each renderer, runs each method of the experiment as one `avos agent=X` run with
`runner.workers` on the same stratified sample of `--tasks` tasks of the default benchmark
(`dataset.sample=N dataset.seed=0`: the 605 set's mix of difficulties), one method after the other as
the sweep runs them, and prints per method the wall time and SR / SPL / MSS / NE. Each renderer
starts with an empty OCR store (a fresh machine's), shared by its methods as in a real sweep;
cities and benchmarks come from the usual cache. Then the table of figures against targets:

- frame time on the largest scene, raster against raycast (`bench_render.py --frames N`, one core each);
- main-table step time: the median over all the methods' episodes of (wall time less reset) / steps
  (two episodes share the two cores, as in a real sweep); the slowest method's median next to it;
- `make run` (PRPSearcher on the 605, `--workers`) and the 9-method main table, extrapolated:
  each run's fixed part (start-up and city loads: its wall time less its episodes' summed flying
  time / workers; a worker loads a scene's city once, whatever the number of tasks) once, the
  flying linearly in the number of tasks (episodes are independent).

Extra ARGS go to avos (e.g. `llm.ocr_cache=false` to time every reading).
"""
from __future__ import annotations

import argparse
import json
import os
import re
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


TARGETS = {"frame": 4.0, "step": 60.0, "make_run": 15.0, "main_table": 90.0}  # x faster, ms, min, min


def frame_ratio(frames: int) -> tuple[float, float]:
    """(raycast, raster) median frame wall time in ms on the largest scene, from bench_render.py."""
    proc = subprocess.run([sys.executable, str(ROOT / "bench" / "bench_render.py"), "--frames", str(frames), "--equivalence", "0"],
                          cwd=ROOT, capture_output=True, text=True)
    m = re.search(r"^\| frame, wall \(median\) \| ([\d.]+) ms \| ([\d.]+) ms \|", proc.stdout, re.M)
    if proc.returncode != 0 or m is None:
        raise SystemExit(f"bench_render.py failed: {(proc.stderr or proc.stdout).strip().splitlines()[-1:]}")
    return float(m.group(1)), float(m.group(2))


def default_renderer() -> str:
    from avos_plugins.citysim.sim import CitySimConfig

    return CitySimConfig().renderer


def fresh_cache(root: Path) -> dict:
    """An AVOS_CACHE whose OCR store is empty and whose cities and benchmarks are the usual ones."""
    from avos_core.cachedir import cache_root

    real = cache_root()
    root.mkdir(parents=True, exist_ok=True)
    for entry in (real.iterdir() if real.is_dir() else ()):
        # not the OCR store, nor the real cache's locks and half-written benchmarks (dot names)
        if entry.name != "ocr" and not entry.name.startswith(".") and not (root / entry.name).exists():
            (root / entry.name).symlink_to(entry)
    return dict(os.environ, LITELLM_LOCAL_MODEL_COST_MAP="True", AVOS_CACHE=str(root))


def run_methods(agents: list[str], renderer: str, args, extra: list[str], out: Path) -> dict:
    """Each method's run on the sample with `renderer`: {agent: (wall s, results, metrics)}."""
    env = fresh_cache(out / "cache")
    runs = {}
    print(f"\n{renderer}: {args.tasks} tasks per method, runner.workers={args.workers}, output {out}")
    print(f"{'method':30s} {'wall s':>8s} {'s/episode':>10s} {'SR':>6s} {'SPL':>6s} {'MSS':>6s} {'NE':>7s}")
    for agent in agents:
        run_dir = out / agent
        cmd = [str(ROOT / ".venv" / "bin" / "avos"), f"agent={agent}", f"dataset.sample={args.tasks}", "dataset.seed=0",
               f"simulator.renderer={renderer}", f"runner.workers={args.workers}", "runner.progress=false",
               f"hydra.run.dir={run_dir}", *extra]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            print(f"{agent:30s} failed: {proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else proc.returncode}")
            continue
        m = json.loads((run_dir / "metrics.json").read_text())
        recs = [json.loads(line) for line in (run_dir / "results.jsonl").read_text().splitlines() if line.strip()]
        runs[agent] = (wall, recs, m)
        t = m["groups"]["total"]
        print(f"{agent:30s} {wall:8.1f} {wall / max(1, m['n_episodes']):10.2f} {t['SR']:6.1f} {t['SPL']:6.1f} "
              f"{t['MSS']:6.1f} {t['NE']:7.1f}", flush=True)
    return runs


def flying(r: dict) -> float:
    """An episode's seconds less its reset (a city is loaded once per worker and scene, however many tasks)."""
    return r["wall_time_s"] - r.get("reset_time_s", 0.0)


def extrapolated_min(wall: float, recs: list[dict], workers: int, tasks: int) -> float:
    """Minutes for the 605: the run's start-up and city loads once, its flying scaled linearly."""
    fly = sum(flying(r) for r in recs) / max(1, workers)
    fixed = max(0.0, wall - fly)
    return (fixed + fly * FULL / max(1, tasks)) / 60.0


def figures(runs: dict, args) -> dict:
    import numpy as np

    per = {a: np.median([flying(r) / max(1, r["steps"]) for r in recs]) * 1000 for a, (_, recs, _) in runs.items()}
    steps = [flying(r) / max(1, r["steps"]) * 1000 for _, recs, _ in runs.values() for r in recs]
    slow = max(per, key=per.get) if per else ""
    out = {"step": float(np.median(steps)) if steps else float("nan"), "slowest": (slow, per.get(slow, float("nan"))),
           "main_table": sum(extrapolated_min(w, recs, args.workers, args.tasks) for w, recs, _ in runs.values())}
    if "prpsearcher" in runs:
        w, recs, _ = runs["prpsearcher"]
        out["make_run"] = extrapolated_min(w, recs, args.workers, args.tasks)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--agent-only", action="store_true", help="time only the agents' per-step compute on pre-rendered frames")
    ap.add_argument("--dataset", default="citysim_mini", help="dataset for --agent-only (default citysim_mini)")
    ap.add_argument("--frames", type=int, default=0, help="frames: --agent-only's walk (default 20), bench_render's poses (default 30)")
    ap.add_argument("--tasks", type=int, default=20, help="stratified sample of the 605 per method (default 20)")
    ap.add_argument("--workers", type=int, default=2, help="runner.workers (default 2)")
    ap.add_argument("--renderers", default="raster,raycast", help="citysim renderers, comma-separated (default both)")
    ap.add_argument("--agents", default="", help="comma-separated agents (default: the experiment's list)")
    ap.add_argument("--out", default="", help="output dir (default: a temporary dir)")
    args, extra = ap.parse_known_args()
    agents = [a for a in args.agents.split(",") if a] or experiment_agents()
    if args.agent_only:
        agent_only(agents, args.dataset, args.frames or 20)
        return
    renderers = [r for r in args.renderers.split(",") if r]
    bad = [r for r in renderers if r not in ("raster", "raycast")]
    if bad:
        raise SystemExit(f"--renderers: unknown {', '.join(bad)}; valid: raster, raycast")
    out = Path(args.out or tempfile.mkdtemp(prefix="avos_bench_main_"))
    ray_ms, raster_ms = frame_ratio(args.frames or 30)
    got = {r: figures(run_methods(agents, r, args, extra, out / r), args) for r in renderers}
    col = lambda key, fmt: " | ".join(fmt(got[r][key]) if key in got[r] else "-" for r in renderers)  # noqa: E731
    print(f"\nthe speed issue's figures ({len(agents)} methods x {args.tasks} tasks per renderer, extrapolated to "
          f"{FULL}; frames: bench_render.py, one core each; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; "
          f"met: judged on citysim's default renderer, {default_renderer()})")
    print("| figure | " + " | ".join(renderers) + " | target | met |")
    print("|---|" + "---|" * len(renderers) + "---|---|")
    ratio = ray_ms / raster_ms
    frame = {"raycast": f"{ray_ms:.1f} ms", "raster": f"{raster_ms:.1f} ms ({ratio:.1f}x faster)"}
    print(f"| frame time, largest scene | " + " | ".join(frame[r] for r in renderers)
          + f" | raster >= {TARGETS['frame']:g}x faster | {'yes' if ratio >= TARGETS['frame'] else 'no'} |")
    judged = got.get(default_renderer()) or got[renderers[0]]  # what a user runs: citysim's default renderer
    met = lambda k: "-" if k not in judged else "yes" if judged[k] <= TARGETS[k] else "no"  # noqa: E731
    print(f"| main-table step time, all methods (median ms; slowest method) | "
          + " | ".join(f"{got[r]['step']:.0f} ({got[r]['slowest'][0]} {got[r]['slowest'][1]:.0f})" for r in renderers)
          + f" | <= {TARGETS['step']:g} | {met('step')} |")
    print(f"| `make run` wall time (605 episodes, {args.workers} workers; min) | " + col("make_run", lambda v: f"{v:.1f}")
          + f" | <= {TARGETS['make_run']:g} | {met('make_run')} |")
    print(f"| the {len(agents)}-method main table on the 605 (min) | " + col("main_table", lambda v: f"{v:.0f}")
          + f" | <= {TARGETS['main_table']:g} | {met('main_table')} |")


if __name__ == "__main__":
    main()
