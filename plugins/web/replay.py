"""Replay of recorded runs: the run dirs under the given roots, their metrics and episodes, and
each step's view re-rendered by flying the trace's actions again in the run's own simulator.

Every path from the browser is relative to a root and must stay inside it after symlinks are
resolved (`confine`); the server reads nothing else.
"""
from __future__ import annotations

import json
import os
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Any, Optional

import numpy as np
from omegaconf import OmegaConf

from avos_core import metrics as M
from avos_core.results import RESULTS, RUN_META, read_results
from avos_core.types import Action, Task
from avos_plugins.web.human import RequestError, jpeg, png

# simulators that re-render offline and deterministically from the task and the actions; any other
# (AirSim needs its live server and its world may have moved) shows the trace without frames
RENDERABLE = ("citysim",)
CACHED_EPISODES = 8  # episodes whose frames are kept in memory
SKIP = {".hydra", "visuals", "__pycache__"}


def confine(roots: list[Path], root: int, path: str, marker: str) -> Path:
    """The directory `path` under roots[root], refused (4xx, one line) unless it stays inside it."""
    if not 0 <= root < len(roots):
        raise RequestError(404, f"no outputs root {root}; valid: 0..{len(roots) - 1}" if roots else "no outputs root is served")
    parts = Path(path).parts
    if not path or "\x00" in path or Path(path).is_absolute() or path.startswith(("/", "\\")) or ".." in parts:
        raise RequestError(400, f"refused path {path!r}: give a path relative to the outputs root, without '..'")
    base = roots[root]
    full = (base / path).resolve()
    if not full.is_relative_to(base):
        raise RequestError(403, f"refused path {path!r}: it leads outside the outputs root (a symlink)")
    if not (full / marker).is_file():
        raise RequestError(404, f"no {marker} under {path!r}")
    return full


def _load_config(run_dir: Path) -> Optional[Any]:
    hydra_cfg = run_dir / ".hydra" / "config.yaml"
    if hydra_cfg.is_file():
        return OmegaConf.load(hydra_cfg)
    meta = run_dir / RUN_META
    if meta.is_file():
        return OmegaConf.create(json.loads(meta.read_text()).get("config") or {})
    return None


class World:
    """The simulator and the tasks of one run dir, for re-rendering its episodes (one at a time)."""

    def __init__(self, run_dir: Path):
        from avos_core import plugins
        from avos_core.config import build

        plugins.load_plugins()
        self.lock = threading.Lock()
        self.sim, self.tasks, self.why = None, {}, ""
        cfg = _load_config(run_dir)
        sim_name = str(OmegaConf.select(cfg, "simulator.name", default="")) if cfg is not None else ""
        if cfg is None:
            self.why = "the run's tasks cannot be loaded: the run dir has neither .hydra/config.yaml nor run.json"
            return
        try:
            dataset = build("dataset", cfg.dataset, "dataset")
            self.tasks = {t.id: t for t in dataset.load()}
        except Exception as exc:  # a dataset that is gone: the trace is still shown
            self.why = f"the run's tasks cannot be loaded ({type(exc).__name__}: {exc})"
            return
        if sim_name not in RENDERABLE:
            self.why = (f"frames cannot be re-rendered: simulator {sim_name!r} is not offline "
                        f"(re-rendered: {', '.join(RENDERABLE)}); the trajectory, distances and actions are shown")
            return
        try:
            self.sim = build("simulator", cfg.simulator, "simulator")
        except Exception as exc:
            self.why = f"frames cannot be re-rendered: simulator {sim_name!r} failed to start ({exc})"


class Replay:
    def __init__(self, roots: list[Path]):
        self.roots = [Path(r).resolve() for r in roots]
        self.lock = threading.Lock()
        self.worlds: dict[Path, World] = {}
        self.frames: OrderedDict[tuple[Path, str], dict[str, Any]] = OrderedDict()

    # ---- browsing ----
    def listing(self) -> dict[str, Any]:
        runs, sweeps = [], []
        for i, base in enumerate(self.roots):
            if not base.is_dir():
                continue
            for d, dirs, files in os.walk(base):  # symlinked dirs are not followed
                dirs[:] = sorted(x for x in dirs if x not in SKIP)
                here = Path(d)
                rel = str(here.relative_to(base))
                if "summary.json" in files:
                    sweeps.append({"root": i, "path": rel})
                if RESULTS in files:
                    m = _read_json(here / "metrics.json") or {}
                    total = (m.get("groups") or {}).get("total") or {}
                    runs.append({"root": i, "path": rel, "agent": m.get("agent") or _agent_of(here),
                                 "n": m.get("n_episodes"), "SR": total.get("SR"), "SR_ci": total.get("SR_ci")})
        runs.sort(key=lambda r: r["path"], reverse=True)
        sweeps.sort(key=lambda r: r["path"], reverse=True)
        return {"roots": [str(r) for r in self.roots], "runs": runs, "sweeps": sweeps}

    def run(self, root: int, path: str) -> dict[str, Any]:
        d = confine(self.roots, root, path, RESULTS)
        records = read_results(d)
        metrics = _read_json(d / "metrics.json") or M.compute(records)
        keys = ("task_id", "difficulty", "category", "outcome", "success", "stopped", "steps", "final_distance",
                "nearest_distance", "spl", "error")
        episodes = [{k: r.get(k) for k in keys} | {"outcome": M.outcome(r)} for r in records]
        cfg = _load_config(d)
        names = {k: str(OmegaConf.select(cfg, f"{k}.name", default="")) for k in ("agent", "simulator", "dataset")} if cfg else {}
        return {"root": root, "path": path, "metrics": metrics, "episodes": episodes, "config": names}

    def sweep(self, root: int, path: str) -> dict[str, Any]:
        d = confine(self.roots, root, path, "summary.json")
        summary = _read_json(d / "summary.json") or {}
        members = []
        for r in summary.get("runs", []):
            member = d / Path(r.get("dir", "")).name  # members are the sweep dir's children (avos_core.sweep.collect)
            rel = str(member.relative_to(self.roots[root])) if (member / RESULTS).is_file() else None
            total = ((r.get("metrics") or {}).get("groups") or {}).get("total") or {}
            members.append({"label": r.get("label"), "path": rel, "error": r.get("error"), "total": total})
        tables = {name: (d / name).read_text() for name in ("summary.md", "main_table.md") if (d / name).is_file()}
        return {"root": root, "path": path, "runs": members, "tables": tables}

    # ---- one episode ----
    def _record(self, d: Path, task: str) -> dict[str, Any]:
        found = [r for r in read_results(d) if r.get("task_id") == task]
        if not found:
            raise RequestError(404, f"no episode of task {task!r} in this run")
        return found[-1]

    def _world(self, d: Path) -> World:
        with self.lock:
            if d not in self.worlds:
                self.worlds[d] = World(d)
            return self.worlds[d]

    def episode(self, root: int, path: str, task: str) -> dict[str, Any]:
        d = confine(self.roots, root, path, RESULTS)
        rec = self._record(d, task)
        world = self._world(d)
        t: Optional[Task] = world.tasks.get(task)
        info: dict[str, Any] = {}
        if t is not None:
            s = t.scene
            info = {"text": t.target_text, "target": list(t.target_position), "start": list(t.start_pose.position),
                    "bounds": [s.x_min, s.x_max, s.y_min, s.y_max, s.z_min, s.z_max],
                    "optimal_path_length": t.optimal_path_length}
        why = world.why or ("" if t is not None else f"task {task!r} is not in the run's dataset any more")
        if not why and not rec.get("trace"):
            why = "the run kept no trace (runner.save_trace=false): only the start view is re-rendered"
        others = [r for r in self.listing()["runs"] if (r["root"], r["path"]) != (root, path)
                  and _has_task(self.roots[r["root"]] / r["path"], task)]
        return {"root": root, "path": path, "record": rec, "task": info, "render": {"ok": world.sim is not None and t is not None,
                                                                                  "why": why},
                "same_task": [{"root": r["root"], "path": r["path"], "agent": r["agent"]} for r in others]}

    def target_image(self, root: int, path: str, task: str) -> bytes:
        d = confine(self.roots, root, path, RESULTS)
        t = self._world(d).tasks.get(task)
        image = t.view().target_image if t is not None else None
        if image is None:
            raise RequestError(404, f"the target image of task {task!r} is not available")
        return png(image)

    def frame(self, root: int, path: str, task: str, step: int) -> bytes:
        d = confine(self.roots, root, path, RESULTS)
        rec = self._record(d, task)
        n = len(rec.get("trace") or [])
        if not 0 <= step <= n:
            raise RequestError(400, f"step {step} is outside the episode: valid 0..{n}")
        world = self._world(d)
        t = world.tasks.get(task)
        if world.sim is None or t is None:
            raise RequestError(404, world.why or f"task {task!r} is not in the run's dataset any more")
        key = (d, task)
        with world.lock:
            with self.lock:
                cached = self.frames.get(key)
                if cached is not None:
                    self.frames.move_to_end(key)
            if cached is None:
                cached = self._render(world, t, rec)
                with self.lock:
                    self.frames[key] = cached
                    while len(self.frames) > CACHED_EPISODES:
                        self.frames.popitem(last=False)
        return cached["frames"][step]

    @staticmethod
    def _render(world: World, task: Task, rec: dict[str, Any]) -> dict[str, Any]:
        """Fly the trace's actions again from the start; the simulator is deterministic, so the
        poses match the trace (checked: a mismatch is drawn on the frames from where it begins)."""
        sim = world.sim
        task = sim.prepare_task(task)
        obs = sim.reset(task)
        frames, diverged = [jpeg(obs.rgb)], None
        for st in rec.get("trace") or []:
            action = Action.from_name(st["action"])
            if action is not Action.STOP:
                obs = sim.step(action).observation
            p = obs.pose
            if diverged is None and not np.allclose([p.x, p.y, p.z, p.yaw], st["pose"][:4], atol=1e-2):
                diverged = st["t"]
            rgb = obs.rgb if diverged is None else _marked(obs.rgb)
            frames.append(jpeg(rgb))
        return {"frames": frames, "diverged": diverged}


def _marked(rgb: np.ndarray) -> np.ndarray:
    import cv2

    out = rgb.copy()
    cv2.putText(out, "re-rendered pose differs from the trace", (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 0, 0), 2)
    return out


def _read_json(p: Path) -> Optional[dict[str, Any]]:
    try:
        return json.loads(p.read_text()) if p.is_file() else None
    except json.JSONDecodeError:
        return None


def _agent_of(d: Path) -> Optional[str]:
    cfg = _load_config(d)
    return str(OmegaConf.select(cfg, "agent.name", default="")) or None if cfg is not None else None


def _has_task(d: Path, task: str) -> bool:
    needle = f'"task_id": {json.dumps(task)}'
    try:
        with open(d / RESULTS, encoding="utf-8") as f:
            return any(needle in line for line in f)
    except OSError:
        return False
