"""Trajectory digests: does a change leave every agent's episodes bit-for-bit the same?

Runs every agent config (`conf/agent/*.yaml` and the plugins' `conf/agent/*.yaml`, less those
that need a person or a network LLM) through the real runner (`avos_core.runner.run`) on a
fixed stratified sample of the default benchmark (`dataset.sample=16`, `dataset.sample_seed=0`,
llm=offline, segmenter=gt), and writes one JSON object: agent -> task id -> sha256 of the
episode's results.jsonl record without its wall time (so trajectory, actions, counters, outcome
and success all count). `--compare` prints what differs between two such files and exits 1 if
anything does (an agent or task present in only one of them counts as a difference).

    python bench/trajectories.py --out base.json [--agents re,fbe] [--sample 16] [--jobs 2] [--benchmark DIR] [ARGS...]
    python bench/trajectories.py --compare base.json new.json

ARGS are further Hydra overrides for every run. The citysim cache key hashes citysim's sources, so
a change to its renderer alone regenerates the benchmark (target images drawn by the new code);
`--benchmark DIR` runs on an already generated benchmark folder instead (the one the first run
printed), so that two digests compare the same tasks. `--jobs N` runs the agents in N processes.
"""
from __future__ import annotations

import argparse
import concurrent.futures as cf
import hashlib
import json
import multiprocessing as mp
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

NEEDS_MORE = {"human"}  # needs a person at a browser
WALL_TIME = ("wall_time_s", "reset_time_s")  # the only record fields that measure the machine, not the episode


def agent_names() -> list[str]:
    found = {p.stem for p in list((ROOT / "conf" / "agent").glob("*.yaml")) + list((ROOT / "plugins").glob("*/conf/agent/*.yaml"))}
    return sorted(found - NEEDS_MORE)


def digest(rec: dict) -> str:
    kept = {k: v for k, v in rec.items() if k not in WALL_TIME}
    return hashlib.sha256(json.dumps(kept, sort_keys=True, allow_nan=True).encode()).hexdigest()


def compose(overrides: list[str]):
    """The run config `avos OVERRIDES` would compose (plugins loaded, schemas stored)."""
    from avos_core import cli, config, plugins

    os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
    plugins.load_plugins()
    config.store_schemas()
    return cli._compose(cli.complete_overrides(overrides))


def run_agent(agent: str, overrides: list[str]) -> dict[str, str]:
    from avos_core import runner

    cfg = compose([f"agent={agent}", "llm=offline", "segmenter=gt", "runner.progress=false", "dataset.progress=false",
                        *overrides])
    if str(cfg.llm.get("name", "")) != "offline":
        raise SystemExit(f"{agent}: llm {cfg.llm.get('name')!r} is not the offline reasoner")
    with tempfile.TemporaryDirectory() as tmp:
        from rich.console import Console

        runner.run(cfg, Path(tmp), console=Console(stderr=True, quiet=True))
        lines = (Path(tmp) / "results.jsonl").read_text().splitlines()
    recs = [json.loads(x) for x in lines]
    print(f"{agent}: {len(recs)} episodes, {sum(r['steps'] for r in recs)} steps, {sum(bool(r['success']) for r in recs)} "
          f"successes, {sum(bool(r.get('error')) for r in recs)} errors", flush=True)
    return {str(r["task_id"]): digest(r) for r in recs}


def pinned_cache(bench_dir: str, overrides: list[str]) -> str:
    """A cache dir in which the default benchmark's current key names `bench_dir`."""
    from avos_plugins.citysim.benchmark.dataset import cache_key

    d = compose(overrides).dataset
    tmp = tempfile.mkdtemp(prefix="avos-pinned-")
    os.symlink(Path(bench_dir).resolve(), Path(tmp) / cache_key(d.size, d.subset, d.seed, list(d.scenes)))
    return tmp


def compare(old_path: str, new_path: str) -> int:
    old, new = (json.loads(Path(p).read_text()) for p in (old_path, new_path))
    same = total = 0
    for agent in sorted(set(old) | set(new)):
        a, b = old.get(agent, {}), new.get(agent, {})
        diff = sorted(t for t in set(a) | set(b) if a.get(t) != b.get(t))
        total += len(set(a) | set(b))
        same += len(set(a) | set(b)) - len(diff)
        if agent not in old or agent not in new:
            print(f"{agent}: only in {old_path if agent in old else new_path}")
        elif diff:
            print(f"{agent}: {len(diff)} of {len(set(a) | set(b))} tasks differ: {', '.join(diff)}")
    print(f"{same} of {total} agent x task episodes identical")
    return 0 if same == total else 1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"))
    ap.add_argument("--out", default="trajectories.json")
    ap.add_argument("--agents", default="", help="comma-separated agent configs (default: all that run offline)")
    ap.add_argument("--sample", type=int, default=16)
    ap.add_argument("--sample-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="agents run in this many processes at once")
    ap.add_argument("--benchmark", default="", help="a generated benchmark folder to run on instead of the cache's")
    a, extra = ap.parse_known_args()
    if a.compare:
        sys.exit(compare(*a.compare))
    overrides = [f"dataset.sample={a.sample}", f"dataset.sample_seed={a.sample_seed}", *extra]
    if a.benchmark:
        overrides.append(f"dataset.cache_dir={pinned_cache(a.benchmark, overrides)}")
    from avos_core.config import build

    bench = build("dataset", compose(overrides).dataset, "dataset").path()  # generated here, once, if not cached
    print(f"benchmark: {Path(bench).resolve().parent}")
    agents = [x for x in a.agents.split(",") if x] or agent_names()
    out: dict[str, dict[str, str]] = {}
    with cf.ProcessPoolExecutor(max(1, a.jobs), mp_context=mp.get_context("spawn")) as ex:
        futures = {name: ex.submit(run_agent, name, overrides) for name in agents}
        for name, fut in futures.items():
            out[name] = fut.result()
            Path(a.out).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")  # after each agent: a partial file to compare
    print(f"wrote {a.out} ({len(out)} agents)")


if __name__ == "__main__":
    main()
