"""Every baseline end to end through the litellm client on the boxes world against the loopback
OpenAI server: its own query kinds reach the model with their images, replies in loose model
formats parse, and nothing errors."""
from __future__ import annotations

import re

import avos_testkit
import pytest
from hydra import compose, initialize_config_dir
from openai_server import OpenAIServer, last_user_text, model_like_answer

from avos_core import plugins, runner
from avos_core.cli import CONF_DIR, complete_overrides
from avos_core.results import read_results

# a phrase of each baseline prompt (conf/prompts/<kind>.txt) -> reply in a loose model format
MARKERS = {
    "unexplored frontiers": "frontier_scores",
    "cut into": "direction_scores",
    "curiosity map says": "wmnav_plan",
    "top-down map of your surroundings": "matrix_action",
    "suggest that the target is ahead": "view_value",
}


def baseline_answer(body) -> str:
    text = last_user_text(body)
    kind = next((k for m, k in MARKERS.items() if m in text), None)
    if kind == "frontier_scores":
        n = int(re.search(r"has (\d+) unexplored", text).group(1))
        return "Scores:\n" + "\n".join(f"Frontier {i + 1}: 0.{(i * 3 + 4) % 10}" for i in range(n))
    if kind == "direction_scores":
        n = len(re.findall(r"^\d+: ", text.split("from the top left:", 1)[1], re.M))
        return "\n".join(f"{i + 1}: {(i * 7 + 3) % 11}" for i in range(n))
    if kind == "wmnav_plan":
        return "Subtask: fly toward the open street\nTarget visible: Yes"
    if kind == "matrix_action":
        feasible = text.split("Feasible actions:", 1)[1].splitlines()[0].split(",")
        return f"1. Nothing related nearby.\n2. Explore.\nAction: **{feasible[-1].strip()}**"
    if kind == "view_value":
        return "I'd say 0.4"
    return model_like_answer(body)


@pytest.mark.parametrize("agent, kinds", [
    ("l3mvn", {"frontier_scores"}), ("wmnav", {"direction_scores", "wmnav_plan"}),
    ("stmr", {"matrix_action"}), ("vlfm", {"view_value"}),
])
def test_baseline_through_litellm(agent, kinds, tmp_path, monkeypatch):
    plugins.load_plugins()
    if "testkit" not in {i.name for i in plugins.plugins()}:
        plugins.register_plugin(avos_testkit, "testkit")
    tasks = avos_testkit.write_task_file(tmp_path / "tasks", 1)
    monkeypatch.setenv("AVOS_TEST_TASKS", str(tasks))
    monkeypatch.setenv("AVOS_BASE_KEY", "sk-baseline-test")
    with OpenAIServer(baseline_answer, faults=["malformed", None, "500"]) as srv:
        args = complete_overrides([
            "simulator=boxes", "dataset=boxes_tasks", f"agent={agent}", "segmenter=gt", "llm=litellm",
            "llm.model=openai/gpt-4o", f"llm.api_base={srv.base_url}", "llm.api_key_env=AVOS_BASE_KEY", "llm.cache=off",
            "llm.retry_backoff_s=0.05", "runner.step_limit=6", "runner.progress=false"])
        with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
            cfg = compose(config_name="config", overrides=args)
        m = runner.run(cfg, tmp_path / "run")
        requests = list(srv.requests)
    recs = read_results(tmp_path / "run")
    assert len(recs) == 1 and m["n_errors"] == 0, [r["error"] for r in recs]
    tot = m["counter_totals"]
    for kind in kinds | {"target_identification"}:
        assert tot.get(f"llm_calls_{kind}", 0) >= 1, f"{agent} never asked {kind}: {tot}"
    texts = [last_user_text(r.body) for r in requests]
    if "matrix_action" in kinds:
        assert any(" U " in t or " U\n" in t for t in texts), "the matrix with the UAV reaches the model"
    if "direction_scores" in kinds:
        assert any(len(r.image_urls()) == 2 and "cut into" in t for r, t in zip(requests, texts))
    assert tot.get("llm_fallbacks", 0) <= tot["llm_calls"]
