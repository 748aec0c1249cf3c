"""PRPSearcher end to end through the litellm client on the boxes world, against the loopback
server with faults: the paper's three query kinds reach the model with their images, every
episode is recorded, and the agent makes about one LLM call per step."""
from __future__ import annotations

import json

import avos_testkit
from hydra import compose, initialize_config_dir
from openai_server import OpenAIServer, model_like_answer

from avos_core import plugins, runner
from avos_core.cli import CONF_DIR, complete_overrides
from avos_core.results import read_results


def test_prpsearcher_through_litellm(tmp_path, monkeypatch):
    plugins.load_plugins()
    if "testkit" not in {i.name for i in plugins.plugins()}:
        plugins.register_plugin(avos_testkit, "testkit")
    tasks = avos_testkit.write_task_file(tmp_path / "tasks", 3)
    monkeypatch.setenv("AVOS_TEST_TASKS", str(tasks))
    monkeypatch.setenv("AVOS_PRP_KEY", "sk-prp-test")
    faults = ["malformed", None, "500", None, None, "429:0.2"]
    with OpenAIServer(model_like_answer, faults=faults) as srv:
        args = complete_overrides([
            "simulator=boxes", "dataset=boxes_tasks", "agent=prpsearcher", "segmenter=gt", "llm=litellm",
            "llm.model=openai/gpt-4o", f"llm.api_base={srv.base_url}", "llm.api_key_env=AVOS_PRP_KEY", "llm.cache=off",
            "llm.retry_backoff_s=0.05", "runner.step_limit=6", "runner.progress=false"])
        with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
            cfg = compose(config_name="config", overrides=args)
        m = runner.run(cfg, tmp_path / "run")
        requests = list(srv.requests)
    recs = read_results(tmp_path / "run")
    assert len(recs) == 3 and not any(r["error"] for r in recs) and m["n_errors"] == 0
    prompts = [r.text() for r in requests]
    related = [r for r, t in zip(requests, prompts) if "separated by periods" in t]
    attraction = [r for r, t in zip(requests, prompts) if "For each of these objects" in t]
    planning = [r for r, t in zip(requests, prompts) if "Feasible actions:" in t]
    assert related and attraction and planning
    assert all(len(r.image_urls()) == 1 for r in related)  # the target image
    assert all(len(r.image_urls()) == 2 for r in planning)  # target image + current view
    assert all(r.body["model"] == "gpt-4o" for r in requests)
    tot = m["counter_totals"]
    assert tot["llm_requests"] == len(requests) and tot["llm_reasks"] >= 1 and tot["llm_transport_retries"] >= 2
    assert tot["llm_calls"] == sum(v for k, v in tot.items() if k.startswith("llm_calls_"))
    steps = sum(r["steps"] for r in recs)
    assert tot["llm_calls_planning"] <= steps
    assert tot["llm_calls"] <= steps + 2 * len(recs) + tot.get("llm_calls_target_identification", 0)
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["counter_totals"] == tot
