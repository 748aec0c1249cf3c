"""The dataset ``citysim``: a generated benchmark, cached on disk, generated on first use."""
from __future__ import annotations

import fcntl
import os
import shutil
from dataclasses import dataclass, field
from typing import Optional
from pathlib import Path

from avos_core.cachedir import cache_root
from avos_core.config import DatasetConfig, check_ranges, result_neutral
from avos_core.interfaces import Dataset
from avos_core.tasks import load_task_file
from avos_core.types import Task

from avos_plugins.citysim.benchmark.plan import FILES_VERSION, GENERATOR_VERSION
from avos_plugins.citysim.cache import CITYSIM_DIR, sources_digest


@dataclass
class CitysimDatasetConfig(DatasetConfig):
    """Options of the generated citysim benchmark."""

    size: int = 2420  # tasks of the full benchmark (the paper's 2420); distributions scale with it
    subset: bool = True  # only the stratified 25% subset (605 of 2420), generated alone
    seed: int = 0  # generator seed: same seed, same files
    scenes: list[str] = field(default_factory=list)  # generate only the planned tasks of these scenes; empty = all six
    cache_dir: str = result_neutral("")  # empty: $AVOS_CACHE, else ~/.cache/avos
    workers: int = result_neutral(2)  # processes that generate on first use
    progress: bool = result_neutral(True)  # progress bar while generating

    def validate(self) -> None:
        check_ranges(self, {"size": (18, None, ">= 18", "every difficulty and category gets a task"),
                            "seed": (0, None, ">= 0"), "workers": (1, None, ">= 1")})


def simulator_digest() -> str:
    """A hash of citysim's and the generator's sources: any change to the cities, the renderer or
    the generator invalidates the cache (GENERATOR_VERSION names the format, this catches the rest)."""
    return sources_digest(CITYSIM_DIR, CITYSIM_DIR / "benchmark")


def cache_key(size: int, subset: bool, seed: int, scenes: Optional[list[str]] = None) -> str:
    only = f"-scenes{'_'.join(sorted(scenes, key=str))}" if scenes else ""
    from avos_plugins.citysim.benchmark.generate import image_renderer

    # target images are drawn by citysim's default renderer, named here so that switching it regenerates
    return (f"citysim-g{GENERATOR_VERSION}f{FILES_VERSION}-{simulator_digest()}-{image_renderer()}-n{size}"
            f"{'-subset' if subset else ''}{only}-s{seed}")


def task_file(folder: Path, subset: bool) -> Optional[Path]:
    """The task file a generated folder holds for the full benchmark or its subset."""
    files = sorted(folder.glob("target_information_*.json"), key=lambda p: int(p.stem.rsplit("_", 1)[1]))
    if not files:
        return None
    return files[0] if subset else files[-1]


def ensure_generated(size: int, subset: bool, seed: int, root: Path, workers: int = 2, progress: bool = True,
                     scenes: Optional[list[str]] = None) -> Path:
    """The task file of this benchmark in the cache, generating it first when it is not there.

    Generation writes into a temporary folder renamed into place when complete, under a file
    lock, so an interrupted or concurrent run never leaves a half-written benchmark behind.
    """
    from avos_plugins.citysim.benchmark.generate import generate

    scenes = [str(s) for s in scenes or []]
    out = root / cache_key(size, subset, seed, scenes)
    full = root / cache_key(size, False, seed, scenes)
    for folder in ([out, full] if subset else [out]):  # the full benchmark holds the subset file, byte-identical
        if folder.is_dir() and task_file(folder, subset):
            return task_file(folder, subset)
    root.mkdir(parents=True, exist_ok=True)
    with open(root / f".{out.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out.is_dir() and task_file(out, subset)):
            tmp = root / f".{out.name}.partial"
            if tmp.is_symlink() or tmp.is_file():  # rmtree refuses a link (a copied cache may hold one)
                tmp.unlink()
            shutil.rmtree(tmp, ignore_errors=True)
            generate(size=size, seed=seed, out=tmp, subset_only=subset, workers=workers, progress=progress,
                     scenes=scenes or None)
            shutil.rmtree(out, ignore_errors=True)
            os.replace(tmp, out)
    return task_file(out, subset)


class CitysimDataset(Dataset):
    """A CityAVOS-style benchmark generated on citysim (see docs/benchmark.md)."""

    name = "citysim"
    Config = CitysimDatasetConfig

    def path(self) -> Path:
        return ensure_generated(self.cfg.size, self.cfg.subset, self.cfg.seed, cache_root(self.cfg.cache_dir),
                                self.cfg.workers, self.cfg.progress, list(self.cfg.scenes))

    def load(self) -> list[Task]:
        return load_task_file(self.path()).tasks
