"""The episode runner: dataset -> episodes -> results.jsonl -> metrics.json / metrics.md."""
from __future__ import annotations

import concurrent.futures as cf
import json
import math
import multiprocessing as mp
import os
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np
from omegaconf import DictConfig, OmegaConf

from avos_core import metrics as M
from avos_core import plugins
from avos_core.config import DatasetConfig, RunnerConfig, as_list, build, build_agent, fingerprint, runner_config, validate
from avos_core.errors import AvosError, BudgetExceeded, InvalidConfig
from avos_core.interfaces import KINDS, LLM, Agent, Simulator
from avos_core.results import ResultsStore
from avos_core.tasks import filter_tasks
from avos_core.types import Action, EpisodeResult, Observation, StepRecord, Task, normalize_yaw

REFERENCE_CONE_DEG = 120.0


def reference_rule(pose_pos: np.ndarray, yaw: float, task: Task) -> bool:
    """The released code's ground-truth early stop: target within 2*step_x and in a 120 degree cone ahead."""
    delta = np.asarray(task.target_position, float) - pose_pos
    if float(np.linalg.norm(delta)) > 2.0 * task.scene.step_x:
        return False
    if math.hypot(delta[0], delta[1]) < 1e-6:
        return True
    bearing = normalize_yaw(math.degrees(math.atan2(delta[1], delta[0])) - yaw)
    return abs(bearing) <= REFERENCE_CONE_DEG / 2.0


OUTCOMES = ("success", "false_stop", "seen_not_stopped", "near_not_seen", "never_near", "error")


def outcome(error: bool, success: bool, stopped: bool, seen_near: bool, within: bool) -> str:
    """Why an episode ended as it did (the failure breakdown), judged from ground truth afterwards."""
    if error:
        return "error"
    if success:
        return "success"
    if stopped:
        return "false_stop"
    if seen_near:
        return "seen_not_stopped"
    return "near_not_seen" if within else "never_near"


class _Judge:
    """The evaluator's ground-truth record of an episode, kept step by step; agents never see it."""

    def __init__(self, target: np.ndarray, radius: float):
        self.target, self.radius = target, radius
        self.nearest: Optional[float] = None
        self.first_within: Optional[int] = None
        self.first_seen: Optional[int] = None
        self.first_seen_near: Optional[int] = None
        self.last_distance: Optional[float] = None

    def see(self, t: int, obs: Observation, sim: Simulator) -> tuple[float, bool]:
        d = float(np.linalg.norm(obs.pose.position - self.target))
        visible = bool(sim.target_visible())
        self.last_distance = d
        self.nearest = d if self.nearest is None else min(self.nearest, d)
        if d <= self.radius and self.first_within is None:
            self.first_within = t
        if visible and self.first_seen is None:
            self.first_seen = t
        if visible and d <= self.radius and self.first_seen_near is None:
            self.first_seen_near = t
        return d, visible


def run_episode(task: Task, sim: Simulator, agent: Agent, rc: RunnerConfig,
                dump_root: Optional[Path] = None) -> EpisodeResult:
    """Fly one episode to Stop or the step limit and judge it with the configured protocol.

    An episode that raises is returned as an errored result that keeps what was done before the
    error (steps, path, trace, time, counters); `BudgetExceeded` propagates to stop the run.
    """
    t0 = time.perf_counter()
    task = sim.prepare_task(task)
    judge = _Judge(np.asarray(task.target_position, float), rc.success_radius)
    steps, path, stopped, ruled, visible = 0, 0.0, False, False, False
    trace: list[dict[str, Any]] = []
    memory, error, reset_s = None, None, 0.0
    try:
        obs = sim.reset(task)
        judge.see(0, obs, sim)
        memory = agent.reset(task.view())
        reset_s = time.perf_counter() - t0
        if dump_root is not None:
            memory.dump_dir = dump_root / f"episode_{task.id}"
            memory.dump_dir.mkdir(parents=True, exist_ok=True)
        limit = rc.step_limit or task.scene.step_limit
        privileged = agent.privileged
        while steps < limit:
            if privileged:
                agent.observe_privileged(sim.privileged_frame())
            decision = agent.act(obs)
            steps += 1
            before = obs.pose
            moved, refused = False, None
            if decision.action is Action.STOP:
                stopped = True
            else:
                out = sim.step(decision.action)
                obs, moved, refused = out.observation, out.moved, out.refused
                path += float(np.linalg.norm(obs.pose.position - before.position))
            distance, visible = judge.see(steps, obs, sim)
            p = obs.pose
            if rc.save_trace:
                trace.append(StepRecord(
                    t=steps, action=decision.action.value, pose=[p.x, p.y, p.z, p.yaw, p.pitch], moved=moved,
                    refused=refused, identified=decision.target_identified, distance=distance, target_in_view=visible,
                    counters={k: float(v) for k, v in memory.counters.items()}, info=dict(decision.info),
                ).__dict__)
            if stopped:
                break
            if rc.protocol == "reference" and reference_rule(p.position, p.yaw, task):
                ruled = True
                break
        agent.finish()
    except (KeyboardInterrupt, SystemExit, BudgetExceeded):
        raise
    except Exception as exc:  # recorded with what was done; the run goes on
        error = _error_text(exc)
    counters = {k: float(v) for k, v in (memory.counters.items() if memory is not None else ())}
    counters["reference_rule_stop"] = float(ruled)
    if error is None:
        error = _mostly_fallbacks(counters, rc)
    final = judge.last_distance
    within = final is not None and final <= rc.success_radius
    if error is not None:
        success = False
    elif rc.protocol == "strict":
        success = stopped and within and visible
    else:
        success = ruled or (stopped and within)
    return EpisodeResult(
        task_id=task.id, scene_id=task.scene.scene_id, difficulty=task.difficulty, category=task.category,
        agent=agent.name, protocol=rc.protocol, success=bool(success), stopped=stopped, steps=steps,
        path_length=path, optimal_path_length=task.optimal_path_length,
        spl=M.spl(bool(success), task.optimal_path_length, path), final_distance=final,
        target_visible_at_end=visible, counters=counters, wall_time_s=time.perf_counter() - t0, error=error,
        trace=trace, privileged_perception=agent.used_privileged,
        outcome=outcome(error is not None, bool(success), stopped, judge.first_seen_near is not None,
                        judge.first_within is not None),
        nearest_distance=judge.nearest, first_within_step=judge.first_within, first_seen_step=judge.first_seen,
        first_seen_near_step=judge.first_seen_near, reset_time_s=reset_s,
    )


def _error_text(exc: BaseException) -> str:
    msg = f"{type(exc).__name__}: {exc}"
    if os.environ.get("AVOS_DEBUG") == "1":
        msg += "\n" + traceback.format_exc()
    return msg


def _mostly_fallbacks(counters: dict[str, float], rc: RunnerConfig) -> Optional[str]:
    """An episode decided mostly by fallback answers measured the endpoint, not the method: an error."""
    calls, fallbacks = counters.get("llm_calls", 0.0), counters.get("llm_fallbacks", 0.0)
    if rc.max_fallback_share is None or calls <= 0 or fallbacks <= rc.max_fallback_share * calls:
        return None
    return (f"FallbackShareExceeded: {fallbacks:.0f} of {calls:.0f} LLM answers were fallbacks "
            f"(runner.max_fallback_share={rc.max_fallback_share}); re-run with runner.retry_errors=true")


def error_result(task: Task, agent_name: str, rc: RunnerConfig, exc: BaseException) -> dict[str, Any]:
    """The record of an episode that could not run at all (a worker process that died)."""
    return EpisodeResult(
        task_id=task.id, scene_id=task.scene.scene_id, difficulty=task.difficulty, category=task.category,
        agent=agent_name, protocol=rc.protocol, success=False, stopped=False, steps=0, path_length=0.0,
        optimal_path_length=task.optimal_path_length, spl=0.0, final_distance=None,
        target_visible_at_end=False, counters={}, wall_time_s=0.0, error=_error_text(exc), outcome="error",
    ).to_dict()


@dataclass
class Worker:
    """Everything one process needs to run episodes: a simulator and an agent per concurrent slot."""

    cfg: DictConfig
    rc: RunnerConfig
    llm: Optional[LLM]
    slots: list[tuple[Simulator, Agent]]
    dump_root: Optional[Path]

    @classmethod
    def create(cls, cfg: DictConfig, run_dir: Optional[Path]) -> "Worker":
        rc = runner_config(cfg)
        llm = build("llm", cfg.llm, "llm") if "llm" in cfg and cfg.llm is not None else None
        seg = build("segmenter", cfg.segmenter, "segmenter") if "segmenter" in cfg and cfg.segmenter is not None else None
        slots = [(build("simulator", cfg.simulator, "simulator"), build_agent(cfg, llm, seg)) for _ in range(rc.concurrency)]
        dump = (run_dir / "visuals") if (rc.dump_visuals and run_dir is not None) else None
        return cls(cfg, rc, llm, slots, dump)

    def run(self, tasks: list[Task], on_result: Callable[[dict[str, Any]], None], stop: threading.Event) -> None:
        """Run `tasks` over the slots; `on_result` is called (serialised) as each one finishes."""
        lock = threading.Lock()
        pending = list(reversed(tasks))

        def loop(slot: tuple[Simulator, Agent]) -> None:
            sim, agent = slot
            while not stop.is_set():
                with lock:
                    if not pending:
                        return
                    task = pending.pop()
                try:
                    rec = run_episode(task, sim, agent, self.rc, self.dump_root).to_dict()
                except (KeyboardInterrupt, SystemExit):
                    raise
                except BudgetExceeded:
                    stop.set()
                    return
                except Exception as exc:  # raised before the episode began (prepare_task): recorded, the run goes on
                    rec = error_result(task, agent.name, self.rc, exc)
                    rec["privileged_perception"] = agent.used_privileged
                with lock:
                    on_result(rec)

        if len(self.slots) == 1:
            loop(self.slots[0])
            return
        with cf.ThreadPoolExecutor(len(self.slots)) as ex:
            for f in [ex.submit(loop, s) for s in self.slots]:
                f.result()

    def close(self) -> None:
        for sim, _ in self.slots:
            sim.close()
        if self.llm is not None:
            self.llm.close()


_worker: Optional[Worker] = None


def init_worker(cfg_yaml: str, run_dir: str, direct: list[tuple[str, str]], path: list[str]) -> None:
    global _worker
    import importlib
    import sys

    from avos_core import plugins

    sys.path[:] = path + [p for p in sys.path if p not in path]
    plugins.load_plugins()
    for name, module in direct:  # plugins the parent registered by hand come along
        if name not in {i.name for i in plugins.plugins()}:
            plugins.register_plugin(importlib.import_module(module), name)
    _one_blas_thread()
    _exit_with_parent(os.getppid())
    _worker = Worker.create(OmegaConf.create(cfg_yaml), Path(run_dir))


def _exit_with_parent(parent: int) -> None:
    """End this worker when the process that started it is gone: a driver killed by SIGTERM (a
    scheduler's pre-emption, `kill`) otherwise leaves its workers flying episodes no one records."""
    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="avos-parent-watch", daemon=True).start()


def run_worker(tasks: list[Task]) -> list[dict[str, Any]]:
    """The records of `tasks`, run by this process's worker; fewer than asked when the LLM budget ran out."""
    assert _worker is not None
    out: list[dict[str, Any]] = []
    _worker.run(tasks, out.append, threading.Event())
    return out


def validate_config(cfg: DictConfig) -> None:
    """Check every component node against its Config dataclass before anything runs."""
    for k in KINDS.values():
        node = OmegaConf.select(cfg, k.path)
        if node is None:
            if k.optional:
                continue
            raise AvosError(f"config {k.path} is missing")
        validate(k.name, node, k.path)
    cls, llm_cfg = (validate("llm", cfg.llm, "llm") if cfg.get("llm") is not None else (None, None))
    if cls is not None:
        cls(llm_cfg).check_ready()


def select_tasks(cfg: DictConfig) -> list[Task]:
    dataset = build("dataset", cfg.dataset, "dataset")
    dc: DatasetConfig = dataset.cfg
    tasks = dataset.load()
    return filter_tasks(tasks, limit=dc.limit, difficulty=as_list(dc.difficulty), category=as_list(dc.category),
                        scene=as_list(dc.scene), ids=as_list(dc.ids), sample=dc.sample, sample_seed=dc.sample_seed)


def _one_blas_thread() -> None:
    """Episodes run BLAS on one thread: the maps' small products gain nothing from more, and
    OpenBLAS workers spinning after each call took the cores from rendering and the other
    episodes (bench/bench_step.py: 20-55% of a step). Results are the same either way."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def run(cfg: DictConfig, run_dir: Path, console=None) -> dict[str, Any]:
    """Run every selected task not yet in `run_dir`'s results, then write the metrics."""
    from rich.console import Console

    _one_blas_thread()
    console = console or Console(stderr=True)
    rc = runner_config(cfg)
    validate_config(cfg)
    tasks = select_tasks(cfg)
    fp, cfg_data = fingerprint(cfg)
    backend = _backend(cfg, run_dir, rc, console)
    # every component is built once before the run dir is touched: a constructor's check (a bad
    # theta) fails the run at start, never in an episode, and leaves no run.json behind
    worker = Worker.create(cfg, run_dir)
    try:
        sim, agent = worker.slots[0]
        if agent.privileged and not sim.ground_truth:
            rgb = [n for n in plugins.names("segmenter") if not plugins.get("segmenter", n).privileged]
            raise AvosError(f"segmenter {cfg.segmenter.name!r} reads the simulator's ground truth, which simulator "
                            f"{cfg.simulator.name!r} does not give; valid segmenters for it: {', '.join(rgb) or '(none installed)'}")
        for t in tasks:
            why = sim.check_task(t)
            if why:
                raise AvosError(f"simulator {cfg.simulator.name!r} cannot run task {t.id}: {why}")
        store = ResultsStore(run_dir, fp, cfg_data)
    except BaseException:
        worker.close()
        raise
    in_driver = rc.backend == "local" and rc.workers == 1
    if not in_driver:
        worker.close()
    if rc.retry_errors:
        store.drop_errors()
    done = store.done_ids()
    todo = [t for t in tasks if t.id not in done]
    selected = {t.id for t in tasks}
    prior = [r for r in store.records if r["task_id"] in selected]
    console.print(f"[bold]avos[/] {len(tasks)} tasks selected, {len(prior)} already done, {len(todo)} to run -> {run_dir}",
                  soft_wrap=True)  # a path broken across lines in a log cannot be copied back

    stats = {"done": len(prior), "succ": sum(bool(r["success"]) for r in prior), "err": 0}

    def record(rec: dict[str, Any]) -> None:
        store.append(rec)
        stats["done"] += 1
        stats["succ"] += bool(rec["success"])
        stats["err"] += bool(rec.get("error"))
        if rc.max_episode_errors is not None and stats["err"] >= rc.max_episode_errors:
            stop.set()

    stop = threading.Event()
    started = time.perf_counter()
    with _progress(console, rc.progress and todo, len(tasks), len(prior)) as advance:
        def on_result(rec: dict[str, Any]) -> None:
            record(rec)
            advance(stats)

        if not in_driver:
            if todo:
                backend.run(todo, on_result, stop)
        else:
            try:
                worker.run(todo, on_result, stop)
            finally:
                worker.close()
    elapsed = time.perf_counter() - started
    records = [r for r in store.records if r["task_id"] in selected]
    result = write_metrics(run_dir, records, str(cfg.agent.get("name", "agent")), console)
    result["wall_time_s"] = elapsed
    missing = len(tasks) - len(records)
    result["incomplete"] = missing
    if missing:
        console.print(f"[yellow]run stopped early: {missing} task(s) not run; re-run with hydra.run.dir={run_dir} to resume[/]",
                      soft_wrap=True)
    if stats["err"] or result["n_errors"]:
        console.print(f"[red]{result['n_errors']} episode(s) ended with an error[/] (see the `error` field in results.jsonl)")
    return result


class Backend:
    """Where the episodes of a run execute (``runner.backend``). The driver (`run`) stays the only
    writer of the run dir: a backend hands every finished episode's record to `on_result`, in the
    driver's process, and stops handing out episodes once `stop` is set. Constructed before the run
    dir is touched, so a bad option or a missing library fails at start."""

    def __init__(self, cfg: DictConfig, run_dir: Path, rc: RunnerConfig, console: Any):
        self.cfg, self.run_dir, self.rc, self.console = cfg, run_dir, rc, console

    def run(self, todo: list[Task], on_result: Callable[[dict[str, Any]], None], stop: threading.Event) -> None:
        raise NotImplementedError

    def batches(self, todo: list[Task]) -> list[list[Task]]:
        """One batch per hand-out: as many tasks as a worker runs at once."""
        chunk = max(1, self.rc.concurrency)
        return [todo[i:i + chunk] for i in range(0, len(todo), chunk)]

    def worker_args(self) -> tuple[str, str, list[tuple[str, str]], list[str]]:
        """What `init_worker` needs in a worker process: the resolved config, the run dir, the plugins
        the driver registered by hand and its import path."""
        return (OmegaConf.to_yaml(self.cfg, resolve=True), str(Path(self.run_dir).resolve()),
                plugins.direct_plugins(), list(sys.path))

    def lost(self, batch: list[Task], exc: BaseException) -> list[dict[str, Any]]:
        """The error records of episodes whose worker died."""
        recs = [error_result(t, str(self.cfg.agent.get("name", "agent")), self.rc, exc) for t in batch]
        seg = self.cfg.get("segmenter")  # the agent would have had it (build_agent hands it to every stage)
        priv = bool(seg and getattr(plugins.get("segmenter", seg.name), "privileged", False))
        for rec in recs:
            rec["privileged_perception"] = priv
        return recs


def backends() -> dict[str, type]:
    """``runner.backend`` name -> Backend class: the built-in ``local`` pool and those plugins add."""
    plugins.load_plugins()
    found: dict[str, type] = {"local": LocalPool}
    for table in reversed(plugins.pm.hook.episode_backends()):
        found.update(table or {})
    return found


def _backend(cfg: DictConfig, run_dir: Path, rc: RunnerConfig, console: Any) -> Backend:
    table = backends()
    if rc.backend not in table:
        raise InvalidConfig("backend", rc.backend, sorted(table), where="runner")
    return table[rc.backend](cfg, run_dir, rc, console)


class LocalPool(Backend):
    """``runner.workers`` processes on this machine; a process that dies takes its episodes with it
    (recorded as errors, run again with ``runner.retry_errors``)."""

    def run(self, todo: list[Task], on_result: Callable[[dict[str, Any]], None], stop: threading.Event) -> None:
        ctx = mp.get_context("spawn")
        with cf.ProcessPoolExecutor(self.rc.workers, mp_context=ctx, initializer=init_worker,
                                    initargs=self.worker_args()) as ex:
            futures = {ex.submit(run_worker, b): b for b in self.batches(todo)}
            try:
                self._collect(futures, on_result, stop)
            except KeyboardInterrupt:
                for g in futures:
                    g.cancel()
                raise

    def _collect(self, futures: dict[cf.Future, list[Task]], on_result: Callable[[dict[str, Any]], None],
                 stop: threading.Event) -> None:
        for f in cf.as_completed(futures):
            try:
                recs = f.result()
            except Exception as exc:  # a worker that died: its episodes are recorded as errors
                recs = self.lost(futures[f], exc)
            for rec in recs:
                on_result(rec)
            if stop.is_set():
                for g in futures:
                    g.cancel()
                return


class _progress:
    """A rich progress bar with episodes done, running SR and ETA (silent when disabled)."""

    def __init__(self, console, enabled: Any, total: int, done: int):
        self.console, self.enabled, self.total, self.done0 = console, bool(enabled), total, done
        self.bar = None

    def __enter__(self) -> Callable[[dict[str, Any]], None]:
        if not self.enabled:
            return lambda stats: None
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

        self.bar = Progress(TextColumn("episodes"), BarColumn(), MofNCompleteColumn(), TextColumn("SR {task.fields[sr]}"),
                            TextColumn("errors {task.fields[err]}"), TimeElapsedColumn(), TextColumn("ETA"),
                            TimeRemainingColumn(), console=self.console, transient=False)
        self.bar.start()
        tid = self.bar.add_task("run", total=self.total, completed=self.done0, sr="-", err=0)

        def advance(stats: dict[str, Any]) -> None:
            sr = f"{100.0 * stats['succ'] / stats['done']:.1f}%" if stats["done"] else "-"
            self.bar.update(tid, completed=stats["done"], sr=sr, err=stats["err"])

        return advance

    def __exit__(self, *exc: Any) -> None:
        if self.bar is not None:
            self.bar.stop()


def write_metrics(run_dir: Path, records: list[dict[str, Any]], label: str, console=None) -> dict[str, Any]:
    """metrics.json, metrics.md and failures.png of one run, and the Table 2 row on the console."""
    from avos_core.sweep import plot_failures

    m = M.compute(records)
    m["agent"] = label
    (run_dir / "metrics.json").write_text(json.dumps(m, indent=2, default=str))
    shown = M.shown_counters([(label, m)])
    groups = [(g.capitalize(), m["groups"][g]) for g in M.GROUPS]
    md = [f"# {M.marked(label, m)}", "",
          f"protocol: {m['protocol']}; episodes: {m['n_episodes']} (errors: {m['n_errors']}, counted as failures); "
          "SR with its 95% Wilson interval", "",
          M.render([(label, m)], "md", shown).rstrip("\n"), "", "## Per category", ""]
    md.append("| category | n | SR [95% CI] | MSS | SPL | NE |\n|---|---|---|---|---|---|")
    for c, s in m["by_category"].items():
        md.append(f"| {c} | {s['n']} | {M.fmt_ci(s['SR'], s['SR_ci'])} | " + " | ".join(M._fmt(s[k]) for k in M.COLUMNS[1:]) + " |")
    md += ["", "## Failure breakdown", "", M.failure_table(groups, "group")]
    if records and plot_failures(groups, run_dir / "failures.png", f"{label}: episode outcomes"):
        md += ["![episode outcomes per difficulty](failures.png)", ""]
    md += ["## 95% intervals (bootstrap over episodes, SR: Wilson)", "", "| group | SR | SPL | MSS | NE |", "|---|---|---|---|---|"]
    md += [f"| {g} | " + " | ".join(M.fmt_ci(s[k], s[f"{k}_ci"]) for k in ("SR", "SPL", "MSS", "NE")) + " |" for g, s in groups]
    md += ["", "## Agent counters (mean per episode)", ""]
    md += [f"- {k}: {v:.3f}" for k, v in m["groups"]["total"].get("counters", {}).items()]
    if m.get("counter_totals"):
        md += ["", "## Agent counters (run totals, errored episodes included)", ""]
        md += [f"- {k}: {v:.6g}" for k, v in m["counter_totals"].items()]
    (run_dir / "metrics.md").write_text("\n".join(md) + "\n")
    if console is not None:
        console.print(M.rich_table([(label, m)], f"{label} ({m['protocol']} protocol, {m['n_episodes']} episodes)", shown))
    return m
