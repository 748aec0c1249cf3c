"""Bad input: one line on stderr naming the thing and the valid choices, exit code 2, no traceback."""
import json

import pytest

from conftest import BOXES_ARGS, run_avos


def one_line_error(p) -> str:
    assert p.returncode == 2, (p.returncode, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.strip().splitlines() if not ln.startswith("avos: warning")]
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("avos: error: ")
    return lines[0]


def test_unknown_group_option(boxes_tasks):
    msg = one_line_error(run_avos(*BOXES_ARGS, "agent=nosuch", tasks=boxes_tasks))
    assert "agent=nosuch" in msg and "valid agent options" in msg and "random_walk" in msg


def test_unknown_experiment(boxes_tasks):
    msg = one_line_error(run_avos(*BOXES_ARGS, "+experiment=nosuch", tasks=boxes_tasks))
    assert "experiment=nosuch" in msg


def test_unknown_component_key(boxes_tasks):
    msg = one_line_error(run_avos(*BOXES_ARGS, "agent.planner.seeed=3", tasks=boxes_tasks))
    assert "agent.planner.seeed" in msg and "seed" in msg and "clearance" in msg


def test_wrong_type(boxes_tasks):
    msg = one_line_error(run_avos(*BOXES_ARGS, "agent.planner.clearance=wide", tasks=boxes_tasks))
    assert "clearance" in msg


def test_bad_runner_protocol(boxes_tasks):
    msg = one_line_error(run_avos(*BOXES_ARGS, "runner.protocol=lenient", tasks=boxes_tasks))
    assert "runner.protocol" in msg and "strict" in msg and "reference" in msg


def test_missing_task_file(tmp_path):
    missing = tmp_path / "nope.json"
    msg = one_line_error(run_avos(*BOXES_ARGS, tasks=missing))
    assert str(missing) in msg


@pytest.mark.parametrize("content, needle", [
    ("[{\"mission_id\": \"1\",", "not valid JSON"),
    ("{\"a\": 1}", "list"),
    ("[{\"mission_id\": \"1\", \"scene_id\": \"b1\"}]", "mission_grade"),
])
def test_malformed_task_file(boxes_tasks, content, needle):
    bad = boxes_tasks.parent / "bad.json"
    bad.write_text(content)
    msg = one_line_error(run_avos(*BOXES_ARGS, tasks=bad))
    assert str(bad) in msg and needle in msg


def test_bad_field_value_names_task_and_field(boxes_tasks):
    tasks = json.loads(boxes_tasks.read_text())
    tasks[2]["mission_grade"] = "7"
    boxes_tasks.write_text(json.dumps(tasks))
    msg = one_line_error(run_avos(*BOXES_ARGS, tasks=boxes_tasks))
    assert "mission_id '3'" in msg, msg
    assert "mission_grade '7'" in msg and "1, 2, 3" in msg


def test_debug_shows_traceback(boxes_tasks):
    p = run_avos(*BOXES_ARGS, "agent.planner.name=nosuch", tasks=boxes_tasks, env={"AVOS_DEBUG": "1"})
    assert p.returncode != 0 and "Traceback" in p.stderr
