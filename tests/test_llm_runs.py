"""Whole runs with the litellm client against the loopback server: a faulty server loses
nothing, keys never reach the run dir, a cached re-run sends zero requests, concurrency
changes nothing but order, budgets stop cleanly, and the MLLM sweep refuses without keys."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import avos_testkit
import llm_probe
from conftest import ROOT, SUPPORT, read_jsonl
from openai_server import OpenAIServer, model_like_answer

from avos_core import plugins, runner
from avos_core.cli import CONF_DIR, complete_overrides

KEY = "sk-run-3c9e2f71aa04b5d8-NEVER-WRITTEN"
KEY_VARS = ("OPENAI_API_KEY", "DASHSCOPE_API_KEY", "ZHIPUAI_API_KEY")
LAUNCH = ("import sys; sys.path.insert(0, {support!r}); import avos_testkit, llm_probe; "
          "from avos_core import cli, plugins; plugins.register_plugin(avos_testkit, 'testkit'); "
          "plugins.register_plugin(llm_probe, 'llm_probe'); sys.argv = ['avos'] + sys.argv[1:]; cli.main()")


@pytest.fixture(scope="module", autouse=True)
def test_plugins():
    plugins.load_plugins()
    names = {i.name for i in plugins.plugins()}
    if "testkit" not in names:
        plugins.register_plugin(avos_testkit, "testkit")
    if "llm_probe" not in names:
        plugins.register_plugin(llm_probe, "llm_probe")


def llm_args(srv: OpenAIServer, cache_dir: Path, *extra: str) -> list[str]:
    return ["simulator=boxes", "dataset=boxes_tasks", "agent=llm_probe", "~segmenter", "llm=litellm",
            "llm.model=openai/gpt-4o", f"llm.api_base={srv.base_url}", "llm.api_key_env=AVOS_RUN_KEY",
            f"llm.cache_dir={cache_dir}", "llm.timeout_s=0.5", "llm.retry_backoff_s=0.05", "llm.retry_backoff_max_s=1.0",
            "runner.progress=false", *extra]


def avos(*args: str, tasks: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    e = {k: v for k, v in os.environ.items() if k not in KEY_VARS and k != "AVOS_LOAD_PLUGINS"}
    e.update({"AVOS_TEST_TASKS": str(tasks), "AVOS_RUN_KEY": KEY, "LITELLM_LOCAL_MODEL_COST_MAP": "True"}, **(env or {}))
    return subprocess.run([sys.executable, "-c", LAUNCH.format(support=str(SUPPORT)), *args], cwd=ROOT, env=e,
                          capture_output=True, text=True, timeout=300)


def flown(recs: list[dict]) -> dict[str, tuple]:
    return {r["task_id"]: (r["success"], r["steps"], r["final_distance"], [(t["action"], t["pose"]) for t in r["trace"]])
            for r in recs}


def grep_tree(root: Path, needle: str) -> list[str]:
    return [str(p) for p in root.rglob("*") if p.is_file() and needle.encode() in p.read_bytes()]


def test_faulty_server_run_loses_nothing_keys_stay_out_and_cached_rerun_sends_nothing(boxes_tasks, tmp_path,
                                                                                     monkeypatch, capfd):
    kinds = ("malformed", "500", "429:0.4", "slow:2", "drop")

    def faults(index, body):  # every third request faulty; 14 and 15 fail too, so with max_retries=1
        if index in (14, 15):  # the query first sent at 13 (dropped, then 500) is unreachable
            return "500"
        return kinds[(index // 3) % len(kinds)] if index % 3 == 1 else None

    run1, run2, cache = tmp_path / "run1", tmp_path / "run2", tmp_path / "cache"
    args = ("runner.step_limit=4", "llm.max_retries=1")
    with OpenAIServer(model_like_answer, fault_fn=faults) as srv:
        compose_run(llm_args(srv, cache, *args), run1, monkeypatch, boxes_tasks)
        recs = read_jsonl(run1 / "results.jsonl")
        assert sorted(r["task_id"] for r in recs) == [str(i) for i in range(1, 7)], "an episode was lost"
        errors = [r for r in recs if r["error"]]
        assert errors and all("LLMUnavailable" in r["error"] and "unreachable after 2 attempts" in r["error"]
                              for r in errors)
        m = json.loads((run1 / "metrics.json").read_text())
        assert m["n_errors"] == len(errors) and m["groups"]["total"]["n"] == 6  # errored episodes count as failures
        tot = m["counter_totals"]
        # every request the server saw is accounted for in some episode, errored ones included
        assert tot["llm_requests"] == srv.count
        assert tot["llm_transport_retries"] >= 3 and tot["llm_reasks"] >= 1 and tot["llm_cost_usd"] > 0
        assert srv.fault_counts().keys() >= {"malformed", "500", "429", "slow", "drop", "ok"}
        assert all(r.body["model"] == "gpt-4o" and len(r.image_urls()) >= 1 for r in srv.requests)
        assert all(r.headers.get("authorization") == f"Bearer {KEY}" for r in srv.requests)
        assert "llm_cost_usd" in (run1 / "metrics.md").read_text()

        # resume: the errored episodes run again against a now healthy server
        srv.fault_fn = None
        compose_run(llm_args(srv, cache, *args, "runner.retry_errors=true"), run1, monkeypatch, boxes_tasks)
        done = read_jsonl(run1 / "results.jsonl")
        assert len(done) == 6 and not any(r["error"] for r in done)

        # the same run through the CLI in a fresh run dir is answered from the cache alone
        srv.reset()
        p = avos(*llm_args(srv, cache, *args, f"hydra.run.dir={run2}"), tasks=boxes_tasks)
        assert p.returncode == 0, p.stderr
        assert srv.count == 0
    again = read_jsonl(run2 / "results.jsonl")
    assert flown(again) == flown(done)
    t2 = json.loads((run2 / "metrics.json").read_text())["counter_totals"]
    assert t2.get("llm_requests", 0) == 0 and t2["llm_cache_hits"] > 0 and t2.get("llm_cost_usd", 0) == 0
    assert "AVOS_RUN_KEY" in (run2 / ".hydra" / "config.yaml").read_text()  # the variable's name, never its value
    out = capfd.readouterr()
    assert not grep_tree(tmp_path, KEY), "the API key was written to disk"
    assert KEY not in out.out + out.err + p.stdout + p.stderr


def compose_run(overrides: list[str], run_dir: Path, monkeypatch, tasks: Path) -> dict:
    monkeypatch.setenv("AVOS_TEST_TASKS", str(tasks))
    monkeypatch.setenv("AVOS_RUN_KEY", KEY)
    overrides = complete_overrides(overrides)  # as the CLI: any documented llm field can be set
    with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
        cfg = compose(config_name="config", overrides=overrides)
    return runner.run(cfg, run_dir)


def test_concurrency_changes_only_the_order(tmp_path, monkeypatch):
    tasks = avos_testkit.write_task_file(tmp_path / "tasks", 6)
    with OpenAIServer(model_like_answer, latency_s=0.02) as srv:
        base = llm_args(srv, tmp_path / "cache", "llm.cache=off")
        compose_run(base, tmp_path / "n1", monkeypatch, tasks)
        n1 = srv.count
        compose_run([*base, "runner.concurrency=6"], tmp_path / "n6", monkeypatch, tasks)
        assert srv.count == 2 * n1
    a, b = read_jsonl(tmp_path / "n1" / "results.jsonl"), read_jsonl(tmp_path / "n6" / "results.jsonl")
    assert flown(a) == flown(b)
    strip = ("llm_cost_usd",)  # float sums: compared with a tolerance below
    for ra, rb in zip(sorted(a, key=lambda r: r["task_id"]), sorted(b, key=lambda r: r["task_id"])):
        assert {k: v for k, v in ra["counters"].items() if k not in strip} == \
               {k: v for k, v in rb["counters"].items() if k not in strip}
        assert ra["counters"]["llm_cost_usd"] == pytest.approx(rb["counters"]["llm_cost_usd"])


def test_budget_stops_the_run_cleanly_and_resume_finishes(tmp_path, monkeypatch, capfd):
    tasks = avos_testkit.write_task_file(tmp_path / "tasks", 6)
    run = tmp_path / "run"
    with OpenAIServer(model_like_answer) as srv:
        base = llm_args(srv, tmp_path / "cache", "llm.cache=off")
        res = compose_run([*base, "llm.max_calls=15"], run, monkeypatch, tasks)
        assert srv.count == 15
        first = read_jsonl(run / "results.jsonl")
        assert 1 <= len(first) < 6 and not any(r["error"] for r in first)  # the interrupted episode is not recorded
        assert res["n_episodes"] == len(first)
        assert capfd.readouterr().err.count("llm.max_calls=15 reached; stopping the run") == 1
        compose_run(base, run, monkeypatch, tasks)  # budget lifted: the run resumes
        after = read_jsonl(run / "results.jsonl")
        assert sorted(r["task_id"] for r in after) == [str(i) for i in range(1, 7)]
        assert after[: len(first)] == first


def test_mllm_sweep_refuses_without_keys_and_names_them(tmp_path):
    sweep = tmp_path / "sweep"
    world = ("simulator=boxes", "dataset=boxes_tasks", "agent=llm_probe", "~segmenter")
    p = avos("+experiment=ablation_mllm", *world, f"hydra.sweep.dir={sweep}", tasks=tmp_path / "none.json",
             env={"AVOS_RUN_KEY": ""})
    assert p.returncode == 2, p.stderr
    line = [ln for ln in p.stderr.splitlines() if ln.startswith("avos: error:")]
    assert len(line) == 1 and all(v in line[0] for v in KEY_VARS), p.stderr
    assert "Traceback" not in p.stderr and not sweep.exists()


def test_key_check_names_only_the_missing_variables(monkeypatch):
    from avos_plugins.litellm_llm.sweep import _options, missing_keys

    for v in KEY_VARS:
        monkeypatch.delenv(v, raising=False)
    monkeypatch.setenv("OPENAI_API_KEY", "sk-x")
    opts = _options("gpt4o,qwen_vl_max,glm_4v_plus,local,offline")
    assert missing_keys(opts) == [("DASHSCOPE_API_KEY", "qwen_vl_max"), ("ZHIPUAI_API_KEY", "glm_4v_plus")]
    assert missing_keys(_options("choice(gpt4o,local)")) == []
    assert missing_keys(["local"], key_env_override="AVOS_NOT_SET_VAR") == [("AVOS_NOT_SET_VAR", "local")]


def test_mllm_summary_has_a_row_per_model(boxes_tasks, tmp_path, monkeypatch):
    """Three runs laid out as a sweep (in-process: cheaper than a multirun subprocess), then the
    core's summariser, which calls this plugin's summarize_sweep hook."""
    from omegaconf import OmegaConf

    from avos_core.sweep import summarize

    sweep = tmp_path / "sweep"
    for v in KEY_VARS:
        monkeypatch.setenv(v, KEY)
    with OpenAIServer(model_like_answer) as srv:
        for i, opt in enumerate(("gpt4o", "qwen_vl_max", "glm_4v_plus")):
            d = sweep / str(i)
            args = ["simulator=boxes", "dataset=boxes_tasks", "agent=llm_probe", "~segmenter", f"llm={opt}",
                    "dataset.limit=2", "runner.step_limit=3", f"llm.api_base={srv.base_url}",
                    f"llm.cache_dir={tmp_path / 'c'}", "runner.progress=false"]
            compose_run(args, d, monkeypatch, boxes_tasks)
            (d / ".hydra").mkdir()
            (d / ".hydra" / "overrides.yaml").write_text(f"- llm={opt}\n- dataset.limit=2\n")
            full = complete_overrides(args)
            with initialize_config_dir(version_base=None, config_dir=str(CONF_DIR)):
                cfg = compose(config_name="config", overrides=full)
            (d / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
        models = [r.body["model"] for r in srv.requests]
    assert set(models) == {"gpt-4o", "qwen-vl-max", "glm-4v-plus"}  # dashscope's provider reaches api_base too
    summarize(sweep)
    table = (sweep / "llm_summary.md").read_text()
    rows = [ln for ln in table.splitlines() if ln.startswith("| llm=")]
    assert [r.split(" | ")[0] for r in rows] == ["| llm=gpt4o (openai/gpt-4o)", "| llm=qwen_vl_max (dashscope/qwen-vl-max)",
                                                 "| llm=glm_4v_plus (openai/glm-4v-plus)"]
    header = [c.strip() for c in table.splitlines()[2].strip("|").split("|")]
    cells = [[c.strip() for c in r.strip("|").split("|")] for r in rows]
    per_step = [float(c[header.index("calls_per_step")]) for c in cells]
    assert per_step == [pytest.approx(4 / 3, abs=0.01)] * 3  # per task: 1 objects + 3 action queries, 3 steps
    cost = [c[header.index("llm_cost_usd")] for c in cells]
    unknown = [c[header.index("llm_cost_unknown")] for c in cells]
    assert float(cost[0]) > 0 and unknown[0] == "0" and unknown[1] != "0"  # only gpt-4o is in litellm's cost map
