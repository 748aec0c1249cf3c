"""Where a step's time goes: one whole step, part by part, for every agent config, on citysim_mini tasks.

Each agent config (`conf/agent/*.yaml` and the plugins' `conf/agent/*.yaml`, less `human`) flies `--tasks`
tasks of `dataset=citysim_mini` through the real episode loop (`avos_core.runner.run_episode`),
with the components built as a run builds them (llm=offline, segmenter=gt, simulator=citysim
with its default renderer unless `--renderer`). Methods are wrapped with time.perf_counter
timers (no agent code is edited); each part's time excludes the wrapped parts it calls, and
what is left of the step is the runner's own overhead (trace records, the judge, the loop).

Parts: render (the renderer's frame), sim (the rest of sim.step / observe: swept move checks,
the frame cache), oracle (`target_visible` and `target_pixels`), privileged (the ground-truth frame
and its hand-over), segment (the segmenter), perceive (the perceiver's own work: maps), reason
(the reasoner's own work), llm (`LLM.ask`: the offline reasoner's identification, GrabCut
included), grabcut (cv2.grabCut, wherever it is called), ocr (the offline reasoner's PP-OCR
engine, each reading it runs; its disk store is off here, `llm.ocr_cache=false`), plan (the planner's own work), runner
(the rest of the step), write (EpisodeResult.to_dict + a results.jsonl append with fsync, per
step), setup (reset of simulator and agent, per step). All in ms per step, means over the steps flown;
`step median` is the median wall time of one step (from one `act` to the next, the last to the
episode's end), `CPU median` the median CPU time of the process over the same spans (all its
threads: the GL thread's and llvmpipe's included; the fairer figure on a shared machine). The OCR engine's one-off load (once per process in a run, once per agent here) is
left out of the figures and printed apart.

    python bench/bench_step.py [--tasks 2] [--agents re,fbe] [--renderer raster|raycast] [--blas-threads N] [ARGS...]

BLAS runs on one thread, as the runner sets it for every episode (threadpoolctl); `--blas-threads N`
instead sets OPENBLAS/OMP/MKL_NUM_THREADS=N before numpy loads (`--blas-threads 0`: the libraries'
defaults), to show what OpenBLAS worker threads spinning between calls cost on two busy cores.
"""
from __future__ import annotations

import argparse
import os
import sys

if "--blas-threads" in sys.argv:
    _n = sys.argv[sys.argv.index("--blas-threads") + 1]
    for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        if _n != "0":
            os.environ[_v] = _n

import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PARTS = ("render", "sim", "oracle", "privileged", "segment", "perceive", "reason", "llm", "grabcut", "ocr", "plan", "runner",
         "write", "setup")


class Timers:
    """Exclusive wall time per label: a wrapped call's time less that of the wrapped calls inside it."""

    def __init__(self):
        self.acc: dict[str, float] = defaultdict(float)
        self.local = threading.local()
        self.undo: list = []

    def run(self, label: str, fn, *a, **k):
        stack = getattr(self.local, "stack", None)
        if stack is None:
            stack = self.local.stack = []
        stack.append(0.0)
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            dt = time.perf_counter() - t
            inner = stack.pop()
            self.acc[label] += dt - inner
            if stack:
                stack[-1] += dt

    def wrap(self, owner, name: str, label: str) -> None:
        """Wrap `owner.name` (a class: every instance; an object: that one) with the `label` timer."""
        if owner is None or not hasattr(owner, name):
            return
        timers = self
        if isinstance(owner, type):
            orig = owner.__dict__.get(name)
            if orig is None:
                return

            def w(self_, *a, **k):
                return timers.run(label, orig, self_, *a, **k)

            setattr(owner, name, w)
            self.undo.append(lambda: setattr(owner, name, orig))
        else:
            orig = getattr(owner, name)

            def w(*a, **k):
                return timers.run(label, orig, *a, **k)

            setattr(owner, name, w)
            self.undo.append(lambda: owner.__dict__.pop(name, None))

    def unwrap(self) -> None:
        while self.undo:
            self.undo.pop()()


NEEDS_MORE = {"human"}  # waits for a person at a browser: the profile would never end


def agent_names() -> list[str]:
    found = {p.stem for p in list((ROOT / "conf" / "agent").glob("*.yaml")) + list((ROOT / "plugins").glob("*/conf/agent/*.yaml"))}
    return sorted(found - NEEDS_MORE)


def profile(agent: str, tasks, extra: list[str], timers: Timers) -> tuple[int, float, str]:
    import cv2
    import numpy as np

    from avos_core import cli
    from avos_core.config import build, build_agent, runner_config
    from avos_core.results import ResultsStore
    from avos_core.runner import run_episode
    from avos_plugins.citysim import city as city_mod
    from avos_plugins.citysim import raster, render

    # the engine is what is timed: readings on disk from an earlier run would skip it
    cfg = cli._compose(cli.complete_overrides([f"agent={agent}", "dataset=citysim_mini", "dataset.progress=false",
                                               "runner.progress=false", "llm.ocr_cache=false", *extra]))
    rc = runner_config(cfg)
    llm = build("llm", cfg.llm, "llm") if cfg.get("llm") is not None else None
    seg = build("segmenter", cfg.segmenter, "segmenter") if cfg.get("segmenter") is not None else None
    sim = build("simulator", cfg.simulator, "simulator")
    ag = build_agent(cfg, llm, seg)
    for cls in (render.Renderer, raster.RasterRenderer):
        timers.wrap(cls, "render", "render")
        timers.wrap(cls, "instance", "oracle")
        timers.wrap(cls, "count_visible", "oracle")
    timers.wrap(city_mod.City, "moves_blocked", "sim")
    timers.wrap(sim, "step", "sim")
    timers.wrap(sim, "observe", "sim")
    timers.wrap(sim, "target_visible", "oracle")
    timers.wrap(sim, "target_pixels", "oracle")
    timers.wrap(sim, "privileged_frame", "privileged")
    timers.wrap(ag, "observe_privileged", "privileged")
    timers.wrap(seg, "segment", "segment")
    timers.wrap(llm, "ask", "llm")
    timers.wrap(ag.perceiver, "perceive", "perceive")
    timers.wrap(ag.reasoner, "reason", "reason")
    timers.wrap(ag.planner, "plan", "plan")
    timers.wrap(sim, "reset", "setup")
    timers.wrap(ag, "reset", "setup")
    grab = cv2.grabCut
    cv2.grabCut = lambda *a, **k: timers.run("grabcut", grab, *a, **k)
    if llm is not None and hasattr(llm, "reader"):  # the offline reasoner's PP-OCR readings (cache misses)
        timers.wrap(llm.reader, "_run", "ocr")
        timers.wrap(llm.reader, "_load", "load")
    marks: list[tuple[float, float]] = []
    act = ag.act

    def act_marked(*a, **k):
        marks.append((time.perf_counter(), time.process_time()))
        return act(*a, **k)

    ag.act = act_marked
    per_step: list[np.ndarray] = []
    steps, wall = 0, 0.0
    try:
        with tempfile.TemporaryDirectory() as tmp:
            store = ResultsStore(Path(tmp), "bench", {})
            for task in tasks:
                t = time.perf_counter()
                marks.clear()
                res = run_episode(task, sim, ag, rc)
                end = time.perf_counter()
                wall += end - t
                per_step.append(np.diff(np.array(marks + [(end, time.process_time())]), axis=0))
                t = time.perf_counter()
                store.append(res.to_dict())
                timers.acc["write"] += time.perf_counter() - t
                steps += res.steps
                if res.error:
                    print(f"  {agent} task {task.id}: {res.error.splitlines()[0]}")
    finally:
        cv2.grabCut = grab
        ag.__dict__.pop("act", None)
        timers.unwrap()
        sim.close()
        if llm is not None:
            llm.close()
    renderer = str(cfg.simulator.get("renderer", "raycast"))
    spans = np.concatenate(per_step) if per_step else np.full((1, 2), np.nan)
    return steps, wall, renderer, tuple(np.median(spans, axis=0) * 1000.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=2, help="citysim_mini tasks per agent (alternating its scenes)")
    ap.add_argument("--agents", default="", help="comma-separated agent configs (default: all)")
    ap.add_argument("--renderer", default="", help="simulator.renderer (default: the simulator's default)")
    ap.add_argument("--blas-threads", default="", help="OPENBLAS/OMP/MKL_NUM_THREADS for this run")
    a, extra = ap.parse_known_args()
    from avos_core import cli, plugins
    from avos_core.config import build

    plugins.load_plugins()
    if not a.blas_threads:  # as the runner sets it in every episode process (avos_core.runner.run)
        from avos_core.runner import _one_blas_thread

        _one_blas_thread()
    if a.renderer:
        extra = [f"simulator.renderer={a.renderer}", *extra]
    cfg = cli._compose(cli.complete_overrides(["dataset=citysim_mini", "dataset.progress=false", *extra]))
    all_tasks = build("dataset", cfg.dataset, "dataset").load()
    by_scene: dict[str, list] = defaultdict(list)
    for t in all_tasks:
        by_scene[str(t.scene.scene_id)].append(t)
    tasks, k = [], 0
    while len(tasks) < min(a.tasks, len(all_tasks)):
        for s in sorted(by_scene):
            if k < len(by_scene[s]) and len(tasks) < a.tasks:
                tasks.append(by_scene[s][k])
        k += 1
    agents = [x for x in a.agents.split(",") if x] or agent_names()
    # cities, their BVH and their GPU data are built once per process: outside the figures
    warm = build("simulator", cfg.simulator, "simulator")
    for t in tasks:
        warm.reset(t)
        warm.city.raycasting_scene
    warm.close()
    blas = "1 (as the runner)" if not a.blas_threads else os.environ.get("OPENBLAS_NUM_THREADS", "default")
    print(f"step profile: {len(tasks)} citysim_mini task(s) per agent (scenes {', '.join(str(t.scene.scene_id) for t in tasks)}), "
          f"llm=offline, segmenter=gt; BLAS threads {blas}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    rows = []
    for name in agents:
        timers = Timers()
        try:
            steps, wall, renderer, median = profile(name, tasks, extra, timers)
        except Exception as exc:  # an agent that cannot be built here is reported, the others go on
            print(f"  {name}: not profiled ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})")
            continue
        if steps == 0:
            continue
        acc = dict(timers.acc)
        load = acc.pop("load", 0.0)
        loop = wall - acc.get("setup", 0.0) - load
        inner = sum(v for k, v in acc.items() if k not in ("setup", "write"))
        acc["runner"] = max(loop - inner, 0.0)
        rows.append((name, renderer, steps, {p: 1000.0 * acc.get(p, 0.0) / steps for p in PARTS}, median, load))
    head = "| agent | renderer | steps | " + " | ".join(PARTS) + " | step total | step median | CPU median |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for name, renderer, steps, ms, median, _ in rows:
        total = sum(ms.values())
        print(f"| {name} | {renderer} | {steps} | " + " | ".join(f"{ms[p]:.1f}" for p in PARTS) + f" | {total:.1f} | {median[0]:.1f} | {median[1]:.1f} |")
    if rows:
        print("(ms per step; each part excludes the wrapped parts it calls; runner = the loop's own rest)")
        loads = [f"{name} {1000 * load:.0f} ms" for name, *_, load in rows if load]
        if loads:
            print(f"OCR engine load (once per process in a run; not in the figures): {', '.join(loads)}")


if __name__ == "__main__":
    main()
