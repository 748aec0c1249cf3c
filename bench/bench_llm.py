"""LLM latency overlap and PRPSearcher's LLM calls per step, against the loopback OpenAI server.

1. Wall time of the same episodes at runner.concurrency=1 and =16, every answer delayed by
   --latency seconds (2 s: a hosted MLLM's typical latency); target >= 10x. The results of the
   two runs must be identical apart from their order.
2. LLM calls per step of PRPSearcher at the CityAVOS step limit (40), without latency;
   target <= 1.1 (the reference: one planning call per step plus two per task).

Both run PRPSearcher (gt segmenter, litellm client, cache off) in the boxes test world.
Usage: python bench/bench_llm.py [--latency 2] [--episodes 32] [--concurrency 16] [--steps 4]
"""
from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests" / "support")]
os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")

import avos_testkit  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from openai_server import OpenAIServer, model_like_answer  # noqa: E402
from rich.console import Console  # noqa: E402

from avos_core import plugins, runner  # noqa: E402
from avos_core.cli import CONF_DIR, complete_overrides  # noqa: E402
from avos_core.results import read_results  # noqa: E402


def run(srv: OpenAIServer, tasks: Path, out: Path, *extra: str) -> tuple[float, list[dict]]:
    args = complete_overrides([
        "simulator=boxes", "dataset=boxes_tasks", "agent=prpsearcher", "segmenter=gt", "llm=litellm",
        "llm.model=openai/gpt-4o", f"llm.api_base={srv.base_url}", "llm.api_key_env=", "llm.cache=off",
        "llm.timeout_s=120", "runner.progress=false", *extra])
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose(config_name="config", overrides=args)
    t0 = time.perf_counter()
    runner.run(cfg, out, console=Console(file=io.StringIO()))
    return time.perf_counter() - t0, read_results(out)


def key(recs: list[dict]) -> dict:
    return {r["task_id"]: (r["success"], r["steps"], r["error"], [(t["action"], t["pose"]) for t in r["trace"]],
                           {k: v for k, v in r["counters"].items() if k != "llm_cost_usd"}) for r in recs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--latency", type=float, default=2.0, help="seconds per answer")
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--concurrency", type=int, default=16)
    ap.add_argument("--steps", type=int, default=4, help="runner.step_limit of the timing runs (keeps N=1 short)")
    ap.add_argument("--skip-timing", action="store_true", help="only measure calls per step")
    a = ap.parse_args()
    plugins.load_plugins()
    plugins.register_plugin(avos_testkit, "testkit")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        tasks = avos_testkit.write_task_file(tmp / "tasks", a.episodes)
        os.environ["AVOS_TEST_TASKS"] = str(tasks)

        with OpenAIServer(model_like_answer) as srv:
            _, recs = run(srv, tasks, tmp / "per_step", "runner.step_limit=40", "runner.concurrency=8")
        steps = sum(r["steps"] for r in recs)
        calls = sum(r["counters"].get("llm_calls", 0) for r in recs)
        print(f"PRPSearcher LLM calls per step: {calls / steps:.3f} ({int(calls)} calls / {steps} steps over "
              f"{len(recs)} episodes, step limit 40; target <= 1.1)")
        per_task = calls - steps
        print(f"  = 1 planning call per step + {per_task / len(recs):.2f} per task; mean episode length "
              f"{steps / len(recs):.1f} steps")

        if a.skip_timing:
            return
        with OpenAIServer(model_like_answer, latency_s=a.latency) as srv:
            t1, r1 = run(srv, tasks, tmp / "n1", f"runner.step_limit={a.steps}", "runner.concurrency=1")
            n1 = srv.count
            tn, rn = run(srv, tasks, tmp / "nN", f"runner.step_limit={a.steps}", f"runner.concurrency={a.concurrency}")
            nn = srv.count - n1
        same = key(r1) == key(rn)
        print(f"{a.episodes} episodes, {a.latency:g} s per LLM answer, step limit {a.steps}: "
              f"concurrency 1: {t1:.1f} s ({n1} requests), concurrency {a.concurrency}: {tn:.1f} s ({nn} requests), "
              f"speed-up {t1 / tn:.1f}x (target >= 10x)")
        print(f"results identical apart from order: {'yes' if same else 'NO'}")
        print(json.dumps({"calls_per_step": calls / steps, "wall_c1_s": t1, f"wall_c{a.concurrency}_s": tn,
                          "speedup": t1 / tn, "identical": same}))


if __name__ == "__main__":
    main()
