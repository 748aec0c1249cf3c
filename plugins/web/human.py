"""The `human` planner: a person's key presses in the browser are the agent's decisions.

The episode runner drives it like any other planner (one per `runner.concurrency` slot), so its
episodes land in the same results.jsonl with the same metrics and resume. What reaches the page
is what the planner holds: the TaskView (text, image, flight box, start) and each Observation's
RGB and pose. The outcome is read back from results.jsonl only after the runner has written it.
"""
from __future__ import annotations

import atexit
import secrets
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import cv2
import numpy as np

from avos_core.config import InvalidConfig, check_ranges, result_neutral
from avos_core.interfaces import Memory, Planner
from avos_core.results import read_results
from avos_core.types import Action, Decision, Observation, TaskView
from avos_nav.motion import predict

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
OPEN_PAGE_S = 5.0  # a page that has not polled for this long is closed


@dataclass
class HumanConfig:
    """Options of the human planner (none changes results: a person decides)."""

    host: str = result_neutral("127.0.0.1")  # address the page is served on; anything but loopback is warned about
    port: int = result_neutral(8765)  # TCP port of the page (0: any free port, printed)
    run_dir: str = result_neutral("")  # where the runner writes results.jsonl; empty: the Hydra run dir
    step_limit: Optional[int] = result_neutral(None)  # shown on the page; the YAML passes runner.step_limit
    workers: int = result_neutral(1)  # must be 1: the YAML passes runner.workers (the page lives in this process)
    backend: str = result_neutral("local")  # must be local: the YAML passes runner.backend
    claim_timeout_s: float = result_neutral(60.0)  # an episode whose page was silent this long may be taken by another page
    linger_s: float = result_neutral(120.0)  # after the last episode, keep serving until every page saw its outcome

    def validate(self) -> None:
        if self.workers != 1:
            raise InvalidConfig("workers", self.workers, "1",
                                "a person flies in the process that serves the page; set runner.workers=1 "
                                "(runner.concurrency=N lets N people fly at once)")
        if self.backend != "local":
            raise InvalidConfig("backend", self.backend, "local", "a person flies in the process that serves the page; "
                                "set runner.backend=local")
        check_ranges(self, {"port": (0, 65535, "0..65535"), "step_limit": (1, None, ">= 1 or null"),
                            "claim_timeout_s": (0, None, ">= 0 (seconds)"), "linger_s": (0, None, ">= 0 (seconds)")})
        if not self.host:
            raise InvalidConfig("host", self.host, "an address such as 127.0.0.1")


def jpeg(rgb: np.ndarray, quality: int = 85) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return buf.tobytes()


def png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return buf.tobytes()


class RequestError(Exception):
    """A request the hub refuses; `status` is its HTTP code, the message one line."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


class Slot:
    """One runner slot's current episode as the page may see it (never ground truth)."""

    def __init__(self) -> None:
        self.episode = 0  # increases with every episode, so a page's request names the one it means
        self.state = "idle"  # idle -> flying -> over -> flying ...
        self.task_id = ""
        self.public: dict[str, Any] = {}
        self.target_png = b""
        self.frame = b""
        self.step = 0
        self.trail: list[list[float]] = []
        self.message = ""
        self.action: Optional[Action] = None
        self.owner: Optional[str] = None


class Session:
    def __init__(self, sid: str):
        self.sid = sid
        self.slot: Optional[Slot] = None
        self.episode = 0
        self.last_task: Optional[str] = None  # flown, outcome not yet acknowledged
        self.outcome: Optional[dict[str, Any]] = None  # of last_task, once the runner wrote it
        self.seen = time.monotonic()
        self.told_done = False


class Hub:
    """What the human planners of one process share with the page: slots, browser sessions."""

    def __init__(self, host: str, port: int, run_dir: Optional[Path], claim_timeout_s: float, linger_s: float):
        self.host, self.run_dir = host, run_dir
        self.claim_timeout_s, self.linger_s = claim_timeout_s, linger_s
        self.cond = threading.Condition()
        self.slots: list[Slot] = []
        self.sessions: dict[str, Session] = {}
        self.finished = False
        self.port = port

    # ---- the planner's side (runner threads) ----
    def new_slot(self) -> Slot:
        with self.cond:
            slot = Slot()
            self.slots.append(slot)
            return slot

    def begin(self, slot: Slot, task: TaskView, limit: Optional[int]) -> None:
        s = task.scene
        image = task.target_image
        with self.cond:
            slot.episode = max(x.episode for x in self.slots) + 1
            slot.state, slot.task_id, slot.step, slot.trail, slot.message = "flying", task.id, 0, [], ""
            slot.action, slot.owner, slot.frame = None, None, b""
            slot.target_png = png(image) if image is not None else b""
            slot.public = {
                "task": task.id, "text": task.target_text, "difficulty": task.difficulty,
                "limit": limit or s.step_limit,
                "bounds": [s.x_min, s.x_max, s.y_min, s.y_max, s.z_min, s.z_max],
                "start": [task.start_pose.x, task.start_pose.y, task.start_pose.z],
            }
            self.cond.notify_all()

    def show(self, slot: Slot, obs: Observation, step: int, message: str) -> None:
        p = obs.pose
        with self.cond:
            slot.frame, slot.step, slot.message, slot.action = jpeg(obs.rgb), step, message, None
            slot.trail.append([round(p.x, 2), round(p.y, 2), round(p.z, 2), round(p.yaw, 1)])
            self.cond.notify_all()

    def await_action(self, slot: Slot) -> Action:
        with self.cond:
            while slot.action is None:
                self.cond.wait(0.5)  # a timeout, so Ctrl-C reaches a runner waiting in the main thread
            return slot.action

    def end(self, slot: Slot) -> None:
        with self.cond:
            for sess in self.sessions.values():
                if sess.slot is slot and sess.episode == slot.episode:
                    sess.slot, sess.last_task = None, slot.task_id
            slot.state, slot.owner, slot.frame = "over", None, b""
            self.cond.notify_all()

    # ---- the page's side (server threads) ----
    def session(self, sid: Optional[str], create: bool) -> Session:
        with self.cond:
            sess = self.sessions.get(sid or "")
            if sess is None:
                if not create:
                    raise RequestError(409, "stale session: this page is not flying an episode here; reload it")
                sess = Session(secrets.token_urlsafe(16))
                self.sessions[sess.sid] = sess
            sess.seen = time.monotonic()
            return sess

    def _claim(self, sess: Session) -> None:
        now = time.monotonic()
        owners = {x.sid: x for x in self.sessions.values()}
        for slot in self.slots:
            if slot.state != "flying" or not slot.frame:
                continue
            holder = owners.get(slot.owner or "")
            if holder is None or holder is sess or now - holder.seen > self.claim_timeout_s:
                if holder is not None and holder is not sess:
                    holder.slot = None  # its page went quiet: the episode goes on with this one
                slot.owner, sess.slot, sess.episode = sess.sid, slot, slot.episode
                return

    def state(self, sess: Session) -> dict[str, Any]:
        with self.cond:
            if sess.last_task is not None:
                if sess.outcome is None:
                    rec = self._record(sess.last_task)
                    if rec is None:
                        return {"state": "judging", "task": sess.last_task}
                    sess.outcome = _outcome(rec)
                return {"state": "over", "task": sess.last_task, "outcome": sess.outcome}
            if sess.slot is None:
                self._claim(sess)
            slot = sess.slot
            if slot is None:
                busy = sum(1 for x in self.slots if x.state == "flying" and x.owner)
                sess.told_done = self.finished
                return {"state": "done" if self.finished else "waiting", "others_flying": busy}
            return {"state": "flying", "episode": slot.episode, "step": slot.step, "trail": slot.trail,
                    "message": slot.message, **slot.public}

    def act(self, sess: Session, episode: Any, step: Any, action_name: Any) -> dict[str, Any]:
        if not isinstance(action_name, str):
            raise RequestError(400, f"field 'action' must be a string; valid: {', '.join(a.value for a in Action)}")
        try:
            action = Action.from_name(action_name)
        except ValueError as exc:
            raise RequestError(400, str(exc)) from None
        if not isinstance(episode, int) or not isinstance(step, int):
            raise RequestError(400, "fields 'episode' and 'step' must be integers (from the last state)")
        with self.cond:
            slot = sess.slot
            if slot is None or slot.episode != episode or slot.state != "flying":
                raise RequestError(409, f"stale request: episode {episode} is not this page's episode now; reload")
            if slot.step != step or slot.action is not None:
                raise RequestError(409, f"stale request: the episode is at step {slot.step}, not {step}")
            slot.action = action
            self.cond.notify_all()
            # answer once the runner has taken the step (or ended the episode), so the page shows its result
            self.cond.wait_for(lambda: slot.episode != episode or slot.state != "flying" or slot.step > step, 30.0)
        return self.state(sess)

    def next_task(self, sess: Session) -> dict[str, Any]:
        with self.cond:
            if sess.outcome is not None:  # acknowledged only once shown
                sess.last_task, sess.outcome = None, None
        return self.state(sess)

    def frame(self, sess: Session, episode: int, kind: str) -> bytes:
        with self.cond:
            slot = sess.slot
            if slot is None or slot.episode != episode:
                raise RequestError(409, f"stale request: episode {episode} is not this page's episode now")
            return slot.frame if kind == "view" else slot.target_png

    def _record(self, task_id: str) -> Optional[dict[str, Any]]:
        if self.run_dir is None:
            return {"task_id": task_id, "outcome": None}
        found = [r for r in read_results(self.run_dir) if r.get("task_id") == task_id]
        return found[-1] if found else None

    # ---- lifetime ----
    def linger(self) -> None:
        """At exit: keep serving until every open page was told the run is done (at most linger_s)."""
        with self.cond:
            self.finished = True
            for slot in self.slots:  # an episode cut by Ctrl-C is over for its page too (and not recorded)
                slot.state = "over"
            for sess in self.sessions.values():
                sess.slot = None
            self.cond.notify_all()
        if self._untold() and self.linger_s > 0:
            print(f"avos web: the run has ended; telling the open pages at {self.url} for up to {self.linger_s:.0f} s "
                  "(Ctrl-C to quit)", file=sys.stderr)
            deadline = time.monotonic() + self.linger_s
            try:
                with self.cond:
                    while time.monotonic() < deadline and self._untold():
                        self.cond.wait(0.5)
            except KeyboardInterrupt:
                pass
        self.stop()

    def _untold(self) -> bool:
        """Open pages (they poll every second) that have not shown "done" yet."""
        now = time.monotonic()
        return any(not s.told_done and now - s.seen < OPEN_PAGE_S for s in self.sessions.values())

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}/fly"

    def stop(self) -> None:
        with _HUBS_LOCK:
            server = _SERVERS.pop(id(self), None)
            if _HUBS.get(self.key) is self:
                del _HUBS[self.key]
        if server is not None:
            server.stop()

    key: tuple[str, int] = ("", 0)


_HUBS: dict[tuple[str, int], Hub] = {}
# the server holds the app, whose replay holds a simulator and tasks: kept here, not on the hub,
# so that nothing the agent holds reaches them
_SERVERS: dict[int, Any] = {}
_HUBS_LOCK = threading.Lock()


def _outcome(rec: dict[str, Any]) -> dict[str, Any]:
    keys = ("success", "outcome", "stopped", "steps", "final_distance", "nearest_distance", "path_length", "error")
    return {k: rec.get(k) for k in keys}


def hydra_run_dir() -> Optional[Path]:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir) if HydraConfig.initialized() else None


def hub_for(cfg: HumanConfig) -> Hub:
    """The process's hub for cfg's address, started (and its URL printed) on first use."""
    from avos_plugins.web.server import Server, create_app

    with _HUBS_LOCK:
        for hub in _HUBS.values():
            if hub.key == (cfg.host, cfg.port) or (cfg.port == 0 and hub.host == cfg.host):
                return hub
        run_dir = Path(cfg.run_dir) if cfg.run_dir else hydra_run_dir()
        hub = Hub(cfg.host, cfg.port, run_dir, cfg.claim_timeout_s, cfg.linger_s)
        server = Server(create_app(hub, [run_dir] if run_dir else []), cfg.host, cfg.port)
        hub.port = server.port
        _SERVERS[id(hub)] = server
        hub.key = (cfg.host, cfg.port)
        _HUBS[hub.key] = hub
    atexit.register(hub.linger)
    print(f"avos web: fly at {hub.url}", file=sys.stderr)
    return hub


class HumanPlanner(Planner):
    """Waits for the person's action on the page each step; Stop is the person's call."""

    name = "human"
    Config = HumanConfig

    def __init__(self, cfg: HumanConfig, llm: Any = None, segmenter: Any = None):
        # the person needs neither; a held gt segmenter would put ground truth within the agent's reach
        super().__init__(cfg, llm=None, segmenter=None)
        self.hub = hub_for(cfg)
        self.slot = self.hub.new_slot()

    def reset(self, task: TaskView, memory: Memory) -> None:
        self.scene = task.scene
        self.last: Optional[tuple[Any, Action]] = None
        self.hub.begin(self.slot, task, self.cfg.step_limit)

    def refusal(self, obs: Observation) -> str:
        """Why the last move left the UAV where it was, from what the UAV itself knows."""
        if self.last is None:
            return ""
        pose, action = self.last
        if action in (Action.TURN_LEFT, Action.TURN_RIGHT) or not np.allclose(pose.position, obs.pose.position, atol=1e-3):
            return ""
        if not self.scene.contains(predict(pose, action, self.scene)):
            return f"{action.value} refused: out of bounds (the flight box ends there)"
        return f"{action.value} refused: collision (something is in the way)"

    def plan(self, obs: Observation, memory: Memory) -> Decision:
        refused = self.refusal(obs)
        memory.counters["refused_moves"] += bool(refused)
        self.hub.show(self.slot, obs, memory.step, refused)
        action = self.hub.await_action(self.slot)
        self.last = (obs.pose, action)
        return Decision(action)

    def finish(self, memory: Memory) -> None:
        self.hub.end(self.slot)
