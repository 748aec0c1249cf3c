"""The published CityAVOS task files (vendored in ``data/``) as the dataset ``cityavos``.

The files are loaded as published and checked by `validate_task_file` (``validate.py``); every
defect is reported, none is fixed. These tasks need the paper's simulator (EmbodiedCity on
AirSim): their positions are AirSim NED metres in a city that citysim does not model.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from avos_core.config import DatasetConfig, one_of
from avos_core.errors import AvosError
from avos_core.hookspecs import hookimpl
from avos_core.interfaces import Dataset
from avos_core.tasks import PAPER_GRADE_COUNTS, load_task_file
from avos_plugins.cityavos.validate import Finding, ValidationReport, validate_task_file
from avos_core.types import Task

DATA_DIR = Path(__file__).resolve().parent / "data"
SUBSETS = (605, 2420)
SUBSET_SOURCES = ("file", "derived")
DEGREE_YAWS = (0.0, 90.0, -90.0, 180.0, -180.0)


@dataclass
class CityAVOSConfig(DatasetConfig):
    """Options of the published CityAVOS dataset."""

    subset: int = one_of(605, SUBSETS)  # 605 (the paper's evaluation set) or 2420 (every task)
    subset_from: str = one_of("file", SUBSET_SOURCES)  # for subset 605: file = target_information_605.json; derived = the base tasks of the 2420 file
    data_dir: str = ""  # folder with the task files, scenes.json and target_image/; empty = the copy shipped with avos


def base_key(task: Task) -> tuple:
    """What the four yaw copies of one base task share: scene, start position, target, text, image."""
    return (task.scene.scene_id, tuple(round(v, 3) for v in task.start_pose.position),
            tuple(round(v, 3) for v in task.target_position), task.target_text, task.target_image_path)


def derive_base_tasks(tasks: list[Task]) -> tuple[list[Task], list[Finding]]:
    """The 605 base tasks of the 2420 file: per base key, the copy with the lowest mission id.

    In the published file that copy is always the one with a degree yaw (0, 90, -90, -180) and
    the copies are ids k, k+605, k+1210, k+1815; anything else is reported.
    """
    groups: dict[tuple, list[Task]] = {}
    for t in tasks:
        groups.setdefault(base_key(t), []).append(t)
    base = sorted((min(g, key=lambda t: int(t.id)) for g in groups.values()), key=lambda t: int(t.id))
    findings = []
    odd_size = [min(g, key=lambda t: int(t.id)).id for g in groups.values() if len(g) != 4]
    if odd_size:
        findings.append(Finding("base_copies", f"{len(odd_size)} base tasks do not have exactly four yaw copies "
                                               f"(first: mission_id {odd_size[0]})", odd_size))
    not_deg = [t.id for t in base if float(t.extras["raw_yaw"]) not in DEGREE_YAWS]
    if not_deg:
        findings.append(Finding("base_yaw", f"{len(not_deg)} base tasks have a yaw that is not 0/90/-90/-180 degrees",
                                not_deg))
    mixed = [min(g, key=lambda t: int(t.id)).id for g in groups.values() if len({t.difficulty for t in g}) > 1]
    if mixed:
        findings.append(Finding("copy_grades", f"{len(mixed)} base tasks have copies with different grades", mixed))
    return base, findings


class CityAVOSDataset(Dataset):
    """The real CityAVOS tasks: 605 (evaluation set) or 2420; needs the paper's simulator."""

    name = "cityavos"
    Config = CityAVOSConfig

    def __init__(self, cfg: CityAVOSConfig):
        super().__init__(cfg)
        self.dir = Path(cfg.data_dir).expanduser() if cfg.data_dir else DATA_DIR
        if not self.dir.is_dir():
            raise AvosError(f"dataset.data_dir {self.dir} is not a folder")

    # any task file's audit (``avos-dataset validate PATH``), for callers that reach it through the registry
    audit = staticmethod(validate_task_file)

    def file(self, subset: int) -> Path:
        return self.dir / f"target_information_{subset}.json"

    def load(self) -> list[Task]:
        if self.cfg.subset == 605 and self.cfg.subset_from == "file":
            return load_task_file(self.file(605)).tasks
        tasks = load_task_file(self.file(2420)).tasks
        return derive_base_tasks(tasks)[0] if self.cfg.subset == 605 else tasks

    def report(self) -> ValidationReport:
        """The validation report of the configured subset, including cross-file checks."""
        base, findings = derive_base_tasks(load_task_file(self.file(2420)).tasks)
        if self.cfg.subset == 605 and self.cfg.subset_from == "derived":
            rep = validate_task_file(self.file(2420), expected_grades=PAPER_GRADE_COUNTS, only_ids=[t.id for t in base],
                                     label=f"{self.file(2420)} (the 605 base tasks)")
        else:
            rep = validate_task_file(self.file(self.cfg.subset), expected_grades=PAPER_GRADE_COUNTS)
            if self.cfg.subset == 605:
                rep.findings += _compare_605(load_task_file(self.file(605)).tasks, base)
        rep.findings += findings
        return rep


def _compare_605(published: list[Task], base: list[Task]) -> list[Finding]:
    """Differences between the published 605 file and the base tasks of the 2420 file."""
    by_key = {base_key(t): t for t in base}
    missing = [t.id for t in published if base_key(t) not in by_key]
    regraded = [t.id for t in published if base_key(t) in by_key and by_key[base_key(t)].difficulty != t.difficulty]
    out = []
    if missing:
        out.append(Finding("subset_mismatch", f"{len(missing)} tasks of the 605 file are not base tasks of the 2420 file",
                           missing))
    if regraded:
        pairs = sorted({(by_key[base_key(t)].extras["mission_grade"], t.extras["mission_grade"])
                        for t in published if t.id in set(regraded)})
        desc = ", ".join(f"{a} in the 2420 file, {b} here" for a, b in pairs)
        out.append(Finding("subset_grades", f"{len(regraded)} tasks of the 605 file have another grade than the same base "
                                            f"task in the 2420 file ({desc})", regraded))
    return out


@hookimpl
def register_datasets(register):
    register(CityAVOSDataset)
