"""The published CityAVOS files: loading, the 605 derivation, and the validation report's findings."""
import json
import shutil

import numpy as np
import pytest

from avos_core.images import write_png
from avos_core.errors import AvosError
from avos_core.tasks import PAPER_GRADE_COUNTS, load_task_file
from avos_plugins.cityavos.validate import validate_task_file
from avos_plugins.cityavos import DATA_DIR, CityAVOSConfig, CityAVOSDataset, derive_base_tasks


@pytest.fixture(scope="module")
def reports():
    out = {}
    for key, cfg in {"605": CityAVOSConfig(subset=605), "2420": CityAVOSConfig(subset=2420),
                     "derived": CityAVOSConfig(subset=605, subset_from="derived")}.items():
        ds = CityAVOSDataset(cfg)
        out[key] = (ds.load(), ds.report())
    return out


def test_counts(reports):
    assert len(reports["605"][0]) == 605
    assert len(reports["2420"][0]) == 2420
    assert len(reports["derived"][0]) == 605


def test_2420_report_flags_every_known_defect(reports):
    rep = reports["2420"][1]
    assert {"radian_yaw", "grade_counts", "scene_without_record", "missing_image", "image_format",
            "scene_frame"} <= rep.codes()
    assert len(rep.by_code("radian_yaw")[0].task_ids) == 1815
    assert "1320/460/640" in rep.by_code("grade_counts")[0].message
    orphan = rep.by_code("scene_without_record")[0].message
    assert "scene 5" in orphan and "scene 6" in orphan and "scene 4" not in orphan
    assert "32 referenced target images are missing" in rep.by_code("missing_image")[0].message
    assert "jpeg by content" in rep.by_code("image_format")[0].message
    frame = rep.by_code("scene_frame")[0].message
    assert "record 1 fits with y and z negated" in frame and "record 4 fits as written" in frame


def test_605_report(reports):
    tasks, rep = reports["605"]
    assert rep.grade_counts == {"1": 330, "2": 176, "3": 99}
    assert "radian_yaw" not in rep.codes()  # the 605 file holds only the degree-yaw copies
    assert {"scene_without_record", "missing_image", "image_format", "scene_frame", "subset_grades"} <= rep.codes()
    assert len(rep.by_code("subset_grades")[0].task_ids) == 61


def test_derived_605_are_the_degree_yaw_copies(reports):
    tasks, rep = reports["derived"]
    assert [t.id for t in tasks] == [str(i) for i in range(1, 606)]
    assert {t.extras["raw_yaw"] for t in tasks} <= {0.0, 90.0, -90.0, -180.0}
    assert rep.grade_counts == {"1": 330, "2": 115, "3": 160}
    assert "grade_counts" in rep.codes()  # 115/160 are far from the paper's 180/95
    assert not {"base_copies", "base_yaw", "copy_grades"} & rep.codes()


def test_derivation_reports_a_missing_copy(tmp_path):
    data = json.loads((DATA_DIR / "target_information_2420.json").read_text())
    (tmp_path / "target_information_2420.json").write_text(json.dumps(data[:-1]))
    shutil.copy(DATA_DIR / "scenes.json", tmp_path)
    tasks = load_task_file(tmp_path / "target_information_2420.json").tasks
    base, findings = derive_base_tasks(tasks)
    assert len(base) == 605
    assert [f.code for f in findings] == ["base_copies"]


def test_clean_file_has_no_findings(tmp_path):
    write_png(tmp_path / "img.png", np.zeros((4, 4, 3), np.uint8))
    (tmp_path / "scenes.json").write_text(json.dumps([{"scene_id": "1", "x_min": -50, "x_max": 50, "y_min": -50,
                                                       "y_max": 50, "z_min": 0, "z_max": 30, "step_x": 10, "step_z": 5}]))
    tasks = [{"mission_id": str(i), "scene_id": "1", "mission_grade": "1", "initial_pos": [0, 0, 5, 0, 0, 90],
              "target_pos": [10, 10, 1], "target_text": "a car", "target_image_path": "img.png", "frame": "enu"}
             for i in range(1, 41)]
    (tmp_path / "t.json").write_text(json.dumps(tasks))
    rep = validate_task_file(tmp_path / "t.json")
    assert rep.findings == [], rep.format()
    rep = validate_task_file(tmp_path / "t.json", expected_grades=PAPER_GRADE_COUNTS)
    assert rep.codes() == {"grade_counts"}  # 40 easy tasks are not a random draw from the paper's mix


@pytest.mark.parametrize("mutate, needle", [
    (lambda t: t.pop("target_pos"), "lacks field(s) target_pos"),
    (lambda t: t.update(initial_pos=[1, 2, 3]), "'initial_pos' must be a list of 6 numbers"),
    (lambda t: t.update(mission_grade="7"), "mission_grade '7'"),
    (lambda t: t.update(colour="red"), "unknown field(s) colour"),
    (lambda t: t.update(category="animal"), "category 'animal'"),
])
def test_malformed_task_file(tmp_path, mutate, needle):
    rec = json.loads((DATA_DIR / "target_information_605.json").read_text())[0]
    mutate(rec)
    (tmp_path / "bad.json").write_text(json.dumps([rec]))
    with pytest.raises(AvosError) as err:
        load_task_file(tmp_path / "bad.json")
    assert needle in str(err.value) and "bad.json" in str(err.value)


def test_not_json_and_bad_options(tmp_path):
    (tmp_path / "x.json").write_text("[{")
    with pytest.raises(AvosError, match="not valid JSON"):
        load_task_file(tmp_path / "x.json")
    with pytest.raises(AvosError, match="valid: 605, 2420"):
        CityAVOSDataset(CityAVOSConfig(subset=100))
    with pytest.raises(AvosError, match="valid: file, derived"):
        CityAVOSDataset(CityAVOSConfig(subset_from="guess"))
