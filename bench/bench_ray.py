"""`runner.backend=local` against `runner.backend=ray` on the same tasks, back to back.

    python bench/bench_ray.py [--sample 48] [--workers 2] [--agent prpsearcher] [ARGS...]
    python bench/bench_ray.py --same [--agents a,b,...]

The first form runs `avos` twice on the same `dataset.sample` tasks (the default dataset,
citysim_605), with the local pool and with a local Ray, `--workers` processes each (one CPU
per Ray worker), and prints wall time, throughput, the Ray start-up cost the backend reports and
whether the two `results.jsonl` are identical (timing fields aside). The machine may be shared:
both runs go back to back so that they see about the same load; `uptime` is printed before each.

`--same` runs every agent config but `human` (or `--agents`) on 8 citysim_mini tasks, as
tests/test_reproducibility.py does, with `backend=local` and `backend=ray` and compares records.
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
AVOS = str(Path(sys.executable).parent / "avos")
TIMING = ("wall_time_s", "reset_time_s")


def lines(run_dir: Path) -> list[str]:
    recs = [json.loads(x) for x in (run_dir / "results.jsonl").read_text().splitlines() if x.strip()]
    for r in recs:
        for k in TIMING:
            r.pop(k, None)
    return sorted(json.dumps(r, sort_keys=True) for r in recs)


def load() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip().split("load average:")[-1].strip()


def side_by_side(args: argparse.Namespace, extra: list[str]) -> None:
    out = Path(tempfile.mkdtemp(prefix="bench_ray_"))
    common = [f"agent={args.agent}", f"dataset.sample={args.sample}", f"runner.workers={args.workers}",
              "runner.progress=false", *extra]
    rows = {}
    for backend in ("local", "ray"):
        run_dir = out / backend
        print(f"{backend}: load average {load()}", flush=True)
        t0 = time.perf_counter()
        p = subprocess.run([AVOS, *common, f"runner.backend={backend}", f"hydra.run.dir={run_dir}"], cwd=ROOT,
                           capture_output=True, text=True, env=dict(os.environ, COLUMNS="200"))  # unwrapped lines
        wall = time.perf_counter() - t0
        if p.returncode != 0:
            sys.exit(f"{backend} run failed ({p.returncode}):\n{p.stderr[-3000:]}")
        m = re.search(r"ready in ([\d.]+) s \(Ray ([\d.]+) s, workers ([\d.]+) s\)", p.stderr)
        rows[backend] = {"wall": wall, "n": len(lines(run_dir)), "startup": m.groups() if m else None}
    same = lines(out / "local") == lines(out / "ray")
    print(f"\n{args.sample} tasks of the default dataset, agent={args.agent}, {args.workers} workers each, {out}")
    print(f"{'backend':8s} {'wall s':>8s} {'episodes':>9s} {'episodes/min':>13s} {'CPU-s/episode':>14s}  start-up")
    for backend, r in rows.items():
        start = (f"workers ready {r['startup'][0]} s (Ray {r['startup'][1]} s + workers {r['startup'][2]} s)"
                 if r["startup"] else "-")
        print(f"{backend:8s} {r['wall']:8.1f} {r['n']:9d} {60 * r['n'] / r['wall']:13.2f} "
              f"{args.workers * r['wall'] / r['n']:14.2f}  {start}")
    print(f"ray / local wall time: {rows['ray']['wall'] / rows['local']['wall']:.3f}; "
          f"results.jsonl identical (timing aside): {same}")


def same_records(agents: list[str]) -> None:
    out = Path(tempfile.mkdtemp(prefix="bench_ray_same_"))
    support = ROOT / "tests" / "support" / "repro_runs.py"
    walls = {}
    for backend, extra in (("local", []), ("ray", ["++runner.backend=ray", "++runner.workers=2"])):
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, str(support), str(out / backend), ",".join(agents), *extra], cwd=ROOT,
                           capture_output=True, text=True)
        walls[backend] = time.perf_counter() - t0
        if p.returncode != 0:
            sys.exit(f"{backend} runs failed ({p.returncode}):\n{p.stderr[-3000:]}")
    differ = [a for a in agents if lines(out / "local" / a) != lines(out / "ray" / a)]
    errors = sum(json.loads(x)["error"] is not None for a in agents for x in lines(out / "local" / a))
    print(f"{len(agents)} agent configs x 8 citysim_mini tasks ({out}): local {walls['local']:.0f} s, "
          f"ray (2 workers) {walls['ray']:.0f} s; errored episodes {errors}")
    print("identical records for every agent" if not differ else f"records differ for: {', '.join(differ)}")
    if differ:
        sys.exit(1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sample", type=int, default=48, help="dataset.sample (default 48)")
    ap.add_argument("--workers", type=int, default=2, help="runner.workers of both runs (default 2)")
    ap.add_argument("--agent", default="prpsearcher")
    ap.add_argument("--same", action="store_true", help="compare records of every agent config on 8 tasks instead")
    ap.add_argument("--agents", default="", help="with --same: comma-separated agent configs (default: all)")
    args, extra = ap.parse_known_args()
    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    if args.same:
        sys.path.insert(0, str(ROOT))
        from avos_core.cli import group_options

        # agent=human waits for a person at each step (tests/test_web.py flies it through its page)
        same_records(args.agents.split(",") if args.agents else [a for a in group_options("agent") if a != "human"])
    else:
        side_by_side(args, extra)


if __name__ == "__main__":
    main()
