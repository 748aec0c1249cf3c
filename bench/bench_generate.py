"""Wall time of generating the citysim 605-task subset (target: under 5 minutes on 2 cores).

Usage: python bench/bench_generate.py [--size 2420] [--workers 2] [--full]
Generates into a temporary folder (not the cache), prints the wall time, the tasks per second,
how many tasks were regenerated, the mean optimal path length and the distributions.
"""
import argparse
import json
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from avos_plugins.citysim.benchmark.generate import generate  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=2420, help="full benchmark size (default 2420)")
    ap.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--full", action="store_true", help="generate all tasks, not the 25%% subset")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench"
        t0 = time.perf_counter()
        cpu0 = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime + resource.getrusage(resource.RUSAGE_SELF).ru_utime
        rep = generate(size=args.size, seed=args.seed, out=out, subset_only=not args.full, workers=args.workers,
                       progress=False)
        wall = time.perf_counter() - t0
        cpu = resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime + resource.getrusage(resource.RUSAGE_SELF).ru_utime - cpu0
    n = rep["n_tasks"]
    print(f"generate {'full' if args.full else 'subset'}: {n} tasks of a {args.size}-task plan, "
          f"{args.workers} worker(s) on {os.cpu_count()} cores")
    print(f"wall time: {wall:.1f} s ({n / wall:.2f} tasks/s); target < 300 s for the 605 subset on 2 cores")
    # on a shared machine the wall time includes other load; CPU time / workers is what 2 idle cores would take
    print(f"CPU time (this process and its workers): {cpu:.1f} s; / {args.workers} workers = {cpu / args.workers:.1f} s; "
          f"load average at the end: {os.getloadavg()[0]:.1f}")
    print(f"regenerated: {rep['regenerated']} tasks; moved to another city: {rep['moved_to_another_city']}; "
          f"failed attempts: {json.dumps(rep['failed_attempts'])}")
    print(f"mean optimal path length: {rep['optimal_path_length_mean']} m")
    print(f"difficulty: {json.dumps(rep['difficulty'])}\ncategory: {json.dumps(rep['category'])}\n"
          f"scene: {json.dumps(rep['scene'])}")


if __name__ == "__main__":
    main()
