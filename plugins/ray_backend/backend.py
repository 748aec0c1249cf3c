"""The Ray episode backend: `runner.workers` actors, each one process like a local pool worker."""
from __future__ import annotations

import collections
import contextlib
import dataclasses
import logging
import os
import socket
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterator, Optional
from urllib.parse import urlsplit

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from avos_core import runner
from avos_core.config import POSITIVE, TIMEOUT, check_ranges
from avos_core.errors import AvosError, InvalidConfig
from avos_core.interfaces import check_choices
from avos_core.types import Task

INSTALL = "pip install 'avos[ray]'"


@dataclass
class RayConfig:
    """`runner.ray`: where the Ray workers run and what each one reserves."""

    # empty: a Ray started on this machine for the run (and kept for the next run of the process);
    # auto: the cluster this machine is part of (`ray start`); host:port: a cluster's GCS; ray://host:port: Ray Client
    address: Optional[str] = None
    num_cpus: float = 1.0  # logical CPUs each worker (one actor = one process) reserves
    num_gpus: float = 0.0  # GPUs each worker reserves
    memory_mb: Optional[int] = None  # memory each worker reserves (a scheduling hint to Ray, not a limit)
    connect_timeout_s: float = 15.0  # a cluster address that accepts no connection within this fails the run
    max_retries: int = 2  # times an episode whose worker process died is run again on a new worker
    object_store_mb: int = 256  # object store of a Ray started for the run (records are small)
    runtime_env: Optional[Dict[str, Any]] = None  # Ray's runtime_env for the workers (pip, working_dir, env_vars)

    def validate(self) -> None:
        check_ranges(self, {
            "num_cpus": (POSITIVE, None, "> 0"), "num_gpus": (0, None, ">= 0"), "memory_mb": (1, None, "> 0 or null"),
            "connect_timeout_s": TIMEOUT, "max_retries": (0, None, ">= 0"),
            "object_store_mb": (64, None, ">= 64")})
        if self.address and self.address != "auto" and _host_port(self.address) is None:
            raise InvalidConfig("address", self.address, "empty, auto, host:port or ray://host:port")


def options(node: Any) -> RayConfig:
    """`runner.ray` as a checked RayConfig (unknown keys and bad values fail on one line)."""
    data = OmegaConf.to_container(node, resolve=True) if OmegaConf.is_config(node) else dict(node or {})
    try:
        obj = OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(RayConfig), data))
    except OmegaConfBaseException as exc:
        key = getattr(exc, "full_key", None) or getattr(exc, "key", None) or "?"
        valid = ", ".join(f.name for f in dataclasses.fields(RayConfig))
        raise AvosError(f"invalid config runner.ray.{key}: {str(exc).splitlines()[0]} (valid keys: {valid})") from None
    check_choices(obj, "runner.ray")
    return obj


def import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise AvosError(f"runner.backend=ray needs Ray, which is not installed ({exc}); install it with {INSTALL}") from None
    return ray


def _host_port(address: str) -> Optional[tuple[str, int]]:
    parts = urlsplit(address if "://" in address else f"gcs://{address}")
    try:
        port = parts.port
    except ValueError:
        return None
    return (parts.hostname, port) if parts.hostname and port else None


def probe(address: str, timeout_s: float) -> None:
    """Fail on one line, within `timeout_s`, when nothing accepts a connection at `address`
    (ray.init would retry for minutes, and a closed port would look like a hang)."""
    host, port = _host_port(address) or ("", 0)
    t0 = time.monotonic()
    try:
        socket.create_connection((host, port), timeout=timeout_s).close()
    except OSError as exc:
        why = "timed out" if isinstance(exc, socket.timeout) else (exc.strerror or str(exc))
        raise AvosError(f"runner.ray.address={address}: no Ray cluster answers there ({why} after "
                        f"{time.monotonic() - t0:.1f} s); start one (`ray start --head`) or leave runner.ray.address "
                        "empty for a Ray on this machine") from None


_ours: Optional[dict[str, Any]] = None  # what the Ray this process started or joined was asked for


def connect(o: RayConfig, workers: int) -> Any:
    """Ray, initialised for `o`: one Ray per process is reused by the runs after it (a sweep's
    members), unless a run asks for another address or more than the local Ray has."""
    global _ours
    ray = import_ray()
    want = {"address": o.address or None, "runtime_env": o.runtime_env,
            "num_cpus": None if o.address else workers * o.num_cpus,
            "num_gpus": None if o.address else workers * o.num_gpus}
    if ray.is_initialized():
        if _ours is not None and _ours["address"] == want["address"] and _ours["runtime_env"] == want["runtime_env"] \
                and (want["address"] or (_ours["num_cpus"] >= want["num_cpus"] and _ours["num_gpus"] >= want["num_gpus"])):
            return ray
        if _ours is None:
            return ray  # initialised by the caller (a notebook, a test): used as it is
        ray.shutdown()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no usage report over the network
    common = dict(logging_level=logging.WARNING, log_to_driver=True, runtime_env=o.runtime_env)
    try:
        if o.address:
            ray.init(address=o.address, **common)
        else:
            with _on_loopback(ray):
                ray.init(num_cpus=want["num_cpus"], num_gpus=want["num_gpus"], include_dashboard=False,
                         object_store_memory=o.object_store_mb * 2**20, **common)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        raise AvosError(f"runner.ray.address={o.address or '(local)'}: Ray did not start: {_last_line(exc)}") from None
    _ours = want
    return ray


@contextlib.contextmanager
def _on_loopback(ray: Any) -> Iterator[None]:
    """A Ray for this run talks over 127.0.0.1 only. Ray replaces a loopback node address by the
    machine's outward one unless it treats the machine as a single-node platform; that switch is
    read by this process's Ray (the constant) and by the Ray processes it starts (the variable)."""
    from ray._private import ray_constants

    var, old_env, old_const = ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR, os.environ.get(
        ray_constants.ENABLE_RAY_CLUSTERS_ENV_VAR), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[var], ray_constants.ENABLE_RAY_CLUSTER = "0", False
    try:
        yield
    finally:  # a later run of this process may join a real cluster
        ray_constants.ENABLE_RAY_CLUSTER = old_const
        if old_env is None:
            os.environ.pop(var, None)
        else:
            os.environ[var] = old_env


def _last_line(exc: BaseException) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[-1] if lines else type(exc).__name__


class _EpisodeWorker:
    """One Ray actor: a process holding a simulator and an agent per slot, as a local pool worker does."""

    def __init__(self, args: tuple, cwd: str):
        if os.path.isdir(cwd):  # relative paths in the config mean what they mean to the driver
            os.chdir(cwd)
        runner.init_worker(*args)

    def pid(self) -> int:
        return os.getpid()

    def run(self, tasks: list[Task]) -> list[dict[str, Any]]:
        return runner.run_worker(tasks)


class RayBackend(runner.Backend):
    """Batches of `runner.concurrency` tasks handed to `runner.workers` Ray actors, one batch per
    actor at a time; an actor that dies is replaced and its batch runs again (up to
    `runner.ray.max_retries` times per episode), so an episode is neither lost nor recorded twice."""

    def __init__(self, cfg: Any, run_dir: Any, rc: Any, console: Any):
        super().__init__(cfg, run_dir, rc, console)
        self.opts = options(rc.ray)
        import_ray()
        if self.opts.address and self.opts.address != "auto":
            probe(self.opts.address, self.opts.connect_timeout_s)  # before the run dir is touched

    def _spawn(self, ray: Any) -> Any:
        o = self.opts
        res: dict[str, Any] = {"num_cpus": o.num_cpus, "num_gpus": o.num_gpus, "max_restarts": 0, "max_task_retries": 0}
        if o.memory_mb:
            res["memory"] = o.memory_mb * 2**20
        return ray.remote(**res)(_EpisodeWorker).remote(self.worker_args(), os.getcwd())

    def run(self, todo: list[Task], on_result: Callable[[dict[str, Any]], None], stop: threading.Event) -> None:
        t0 = time.perf_counter()
        ray = connect(self.opts, self.rc.workers)
        from ray.exceptions import RayActorError, RayTaskError

        t_connect = time.perf_counter() - t0
        queue = collections.deque(self.batches(todo))
        actors = [self._spawn(ray) for _ in range(min(self.rc.workers, len(queue)))]
        pids = [a.pid.remote() for a in actors]
        try:
            try:
                ray.get(pids)
            except RayActorError as exc:
                raise AvosError(f"a Ray worker could not start: {_last_line(exc)}") from None
            where = self.opts.address or "a Ray on this machine"
            self._say(f"ray: {len(actors)} worker(s) on {where} ready in {time.perf_counter() - t0:.1f} s "
                      f"(Ray {t_connect:.1f} s, workers {time.perf_counter() - t0 - t_connect:.1f} s)")
            tries: collections.Counter = collections.Counter()
            running: dict[Any, tuple[int, list[Task]]] = {}

            def hand_out(i: int) -> None:
                if queue and not stop.is_set():
                    batch = queue.popleft()
                    running[actors[i].run.remote(batch)] = (i, batch)

            for i in range(len(actors)):
                hand_out(i)
            while running:
                [ref], _ = ray.wait(list(running), num_returns=1)
                i, batch = running.pop(ref)
                died = False
                try:
                    recs = ray.get(ref)
                except RayActorError as exc:  # the process died mid-batch: nothing of it was recorded
                    pid = self._pid(ray, pids[i])
                    ray.kill(actors[i])
                    actors[i] = self._spawn(ray)
                    pids[i] = actors[i].pid.remote()
                    for t in batch:
                        tries[t.id] += 1
                    again = [t for t in batch if tries[t.id] <= self.opts.max_retries]
                    given_up = [t for t in batch if tries[t.id] > self.opts.max_retries]
                    if again:
                        queue.appendleft(again)
                    self._say(f"[yellow]ray worker (pid {pid}) died: {_last_line(exc)[:120]}; "
                              + (f"re-running task(s) {', '.join(t.id for t in again)} on a new worker" if again else "")
                              + (f"; task(s) {', '.join(t.id for t in given_up)} recorded as errors after "
                                 f"{self.opts.max_retries} retries" if given_up else "") + "[/]")
                    recs = self.lost(given_up, exc) if given_up else []
                    died = True
                except RayTaskError as exc:  # raised outside any episode (episodes record their own errors)
                    recs = self.lost(batch, exc.cause if isinstance(exc.cause, BaseException) else exc)
                for rec in recs:
                    on_result(rec)
                if not died and len(recs) < len(batch):
                    stop.set()  # a worker stopped short of its batch: the LLM budget is spent
                if stop.is_set():
                    return
                hand_out(i)
        finally:
            for a in actors:
                ray.kill(a)

    @staticmethod
    def _pid(ray: Any, ref: Any) -> str:
        try:
            return str(ray.get(ref, timeout=1))
        except Exception:  # the actor died before it said
            return "?"

    def _say(self, text: str) -> None:
        if self.console is not None:
            self.console.print(text)
