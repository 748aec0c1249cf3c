"""The litellm client against a real loopback OpenAI-compatible server: messages, parsing,
re-asks, transport faults, Retry-After, cost, budget, cache and thread safety."""
from __future__ import annotations

import base64
import json
import threading
import time
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
from omegaconf import OmegaConf

import llm_probe
from openai_server import MALFORMED, OpenAIServer

from avos_core import plugins
from avos_core.config import build
from avos_core.errors import AvosError, BudgetExceeded
from avos_core.queries import ParseError, Query
from avos_core.types import Action

KEY = "sk-test-7f3a9c1e5b2d4086-DO-NOT-LEAK"


class EchoQuery(Query):
    """A minimal query: the answer must be one of a few words."""

    kind = "llm_test_echo"

    def __init__(self, word: str = "alpha", image: np.ndarray | None = None):
        self.word, self.image = word, image

    def variables(self):
        return {"word": self.word}

    def images(self):
        return {"view": self.image} if self.image is not None else {}

    def parse(self, text):
        t = text.strip().lower().rstrip(".")
        if t not in ("alpha", "beta", "gamma"):
            raise ParseError(f"expected alpha, beta or gamma, got {text[:20]!r}")
        return t

    def fallback(self):
        return "fallback"


@pytest.fixture(scope="module", autouse=True)
def probe_plugin():
    if "llm_probe" not in {p.name for p in plugins.plugins()}:
        plugins.register_plugin(llm_probe, "llm_probe")


@pytest.fixture
def prompts(tmp_path: Path) -> Path:
    d = tmp_path / "prompts"
    d.mkdir()
    (d / "llm_test_echo.txt").write_text("Repeat the word $word, lower case, nothing else.\n")
    (d / "llm_test_bad.txt").write_text("This uses $missing.\n")
    return d


def make(server: OpenAIServer, prompts: Path, tmp_path: Path, monkeypatch, **over):
    monkeypatch.setenv("AVOS_TEST_LLM_KEY", KEY)
    node = {"name": "litellm", "model": "openai/gpt-4o", "api_base": server.base_url, "api_key_env": "AVOS_TEST_LLM_KEY",
            "cache": "off", "cache_dir": str(tmp_path / "cache"), "prompts_dir": str(prompts), "timeout_s": 2.0,
            "retry_backoff_s": 0.05, "retry_backoff_max_s": 0.2, **over}
    llm = build("llm", OmegaConf.create(node), "llm")
    llm.check_ready()
    return llm


def word_server(**kw) -> OpenAIServer:
    """Answers the echo prompt with its word (in a chatty way a real model might)."""

    def answer(body):
        text = json.dumps(body["messages"][0]["content"])
        for w in ("alpha", "beta", "gamma"):
            if w in text:
                return w.capitalize() + "."
        return "?"

    return OpenAIServer(answer, **kw)


def test_request_carries_model_images_as_jpeg_and_no_key_in_body(prompts, tmp_path, monkeypatch):
    img = np.zeros((480, 960, 3), np.uint8)
    img[:, :480] = (255, 0, 0)  # left half red: the colour order must survive the RGB -> JPEG trip
    with word_server() as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, image_max_side=320)
        c = Counter()
        assert llm.ask(EchoQuery("beta", img), c) == "beta"
        assert srv.count == 1
        rec = srv.requests[0]
        assert rec.body["model"] == "gpt-4o" and rec.body["temperature"] == 0.0 and rec.body["max_tokens"] == 300
        assert rec.headers["authorization"] == f"Bearer {KEY}"
        assert KEY not in json.dumps(rec.body)
        assert "Repeat the word beta" in rec.text() and "[image: view]" in rec.text()
        (url,) = rec.image_urls()
        assert url.startswith("data:image/jpeg;base64,")
        raw = base64.b64decode(url.split(",", 1)[1])
        assert raw[:3] == b"\xff\xd8\xff"
        dec = cv2.cvtColor(cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
        assert dec.shape == (160, 320, 3)  # longer side shrunk to image_max_side, aspect kept
        assert dec[80, 40, 0] > 200 and dec[80, 40, 2] < 60 and dec[80, 280].max() < 60
    assert c["llm_calls"] == 1 and c["llm_requests"] == 1 and c["llm_reasks"] == 0
    assert c["llm_prompt_tokens"] > 85 and c["llm_completion_tokens"] == 1


def test_unparseable_answers_are_reasked_then_fall_back(prompts, tmp_path, monkeypatch):
    with word_server(faults=["malformed", None]) as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch)
        c = Counter()
        assert llm.ask(EchoQuery("gamma"), c) == "gamma"
        second = srv.requests[1].body["messages"]
        assert [m["role"] for m in second] == ["user", "assistant", "user"]
        assert second[1]["content"] == MALFORMED and "could not be used" in second[2]["content"]
        assert c["llm_reasks"] == 1 and c["llm_fallbacks"] == 0 and c["llm_requests"] == 2
    with word_server(faults=["malformed"] * 3) as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, max_reasks=2)
        c = Counter()
        assert llm.ask(EchoQuery("gamma"), c) == "fallback"
        assert srv.count == 3 and c["llm_reasks"] == 2 and c["llm_fallbacks"] == 1 and c["llm_calls"] == 1


def test_probe_action_parse_is_tolerant_of_real_model_output():
    q = llm_probe.ProbeAction(0, "car", [], np.zeros((2, 2, 3), np.uint8), np.zeros((2, 2, 3), np.uint8))
    assert q.parse("I choose: GO_UP") is Action.GO_UP or q.parse("I choose: go up.") is Action.GO_UP
    assert q.parse("**Turn Left**") is Action.TURN_LEFT
    with pytest.raises(ParseError):
        q.parse("hover in place")


@pytest.mark.parametrize("fault", ["500", "503", "drop", "badjson", "slow:5"])
def test_transport_faults_are_retried_and_counted(fault, prompts, tmp_path, monkeypatch):
    with word_server(faults=[fault, fault]) as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, timeout_s=0.5)
        c = Counter()
        t0 = time.monotonic()
        assert llm.ask(EchoQuery("alpha"), c) == "alpha"
        assert time.monotonic() - t0 < 4.0
        assert srv.count == 3 and c["llm_transport_retries"] == 2 and c["llm_requests"] == 3 and c["llm_reasks"] == 0


def test_429_retry_after_is_honoured(prompts, tmp_path, monkeypatch):
    with word_server(faults=["429:1.2"]) as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, retry_backoff_max_s=5.0)
        c = Counter()
        assert llm.ask(EchoQuery("alpha"), c) == "alpha"
        first, second = srv.requests
        assert second.t - first.t >= 1.15, "the retry came before Retry-After elapsed"
        assert c["llm_transport_retries"] == 1


def test_unreachable_after_retries_raises_and_refusals_are_not_retried(prompts, tmp_path, monkeypatch):
    from avos_plugins.litellm_llm.client import LLMRequestError, LLMUnavailable

    with word_server(faults=["500"] * 10) as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, max_retries=2)
        c = Counter()
        with pytest.raises(LLMUnavailable, match="unreachable after 3 attempts") as ei:
            llm.ask(EchoQuery("alpha"), c)
        assert KEY not in str(ei.value) and srv.count == 3 and c["llm_transport_retries"] == 2
    with word_server(faults=["401"]) as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch)
        with pytest.raises(LLMRequestError):
            llm.ask(EchoQuery("alpha"), Counter())
        assert srv.count == 1
        port = srv.port
    # the server is gone: connection refused, retried, then unreachable
    llm = make(type("S", (), {"base_url": f"http://127.0.0.1:{port}/v1"})(), prompts, tmp_path, monkeypatch,
               max_retries=1)
    with pytest.raises(LLMUnavailable):
        llm.ask(EchoQuery("alpha"), Counter())


def test_cost_from_litellm_cost_map_and_overrides(prompts, tmp_path, monkeypatch):
    with word_server() as srv:
        c = Counter()
        make(srv, prompts, tmp_path, monkeypatch).ask(EchoQuery("alpha"), c)
        expect = c["llm_prompt_tokens"] * 2.5e-6 + c["llm_completion_tokens"] * 1e-5  # gpt-4o in the local cost map
        assert c["llm_cost_usd"] == pytest.approx(expect) and c["llm_cost_unknown"] == 0
        c = Counter()
        make(srv, prompts, tmp_path, monkeypatch, model="openai/avos-unpriced-model").ask(EchoQuery("alpha"), c)
        assert c["llm_cost_unknown"] == 1 and c["llm_cost_usd"] == 0
        c = Counter()
        make(srv, prompts, tmp_path, monkeypatch, model="openai/avos-unpriced-model", input_cost_per_token=1e-3,
             output_cost_per_token=2e-3).ask(EchoQuery("alpha"), c)
        assert c["llm_cost_usd"] == pytest.approx(c["llm_prompt_tokens"] * 1e-3 + c["llm_completion_tokens"] * 2e-3)


def test_budget_and_max_calls_stop_the_run(prompts, tmp_path, monkeypatch):
    with word_server() as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, max_calls=2)
        llm.ask(EchoQuery("alpha"), Counter())
        llm.ask(EchoQuery("beta"), Counter())
        with pytest.raises(BudgetExceeded, match="max_calls=2"):
            llm.ask(EchoQuery("gamma"), Counter())
        assert srv.count == 2
        llm = make(srv, prompts, tmp_path, monkeypatch, budget_usd=1e-9)
        llm.ask(EchoQuery("alpha"), Counter())  # the first call is allowed, then the budget is spent
        with pytest.raises(BudgetExceeded, match="budget_usd"):
            llm.ask(EchoQuery("beta"), Counter())
        with pytest.raises(AvosError, match="input_cost_per_token"):
            make(srv, prompts, tmp_path, monkeypatch, model="openai/avos-unpriced-model", budget_usd=1.0)


def test_cache_on_replay_off(prompts, tmp_path, monkeypatch):
    img = np.full((20, 30, 3), 7, np.uint8)
    with word_server() as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, cache="on")
        c1 = Counter()
        assert llm.ask(EchoQuery("beta", img), c1) == "beta"
        assert srv.count == 1
        c2 = Counter()
        again = make(srv, prompts, tmp_path, monkeypatch, cache="on")
        assert again.ask(EchoQuery("beta", img.copy()), c2) == "beta"
        assert srv.count == 1 and c2["llm_cache_hits"] == 1 and c2["llm_requests"] == 0
        other = img.copy()
        other[0, 0] = 200  # different image content: a different key
        again.ask(EchoQuery("beta", other), Counter())
        assert srv.count == 2
        files = list((tmp_path / "cache").rglob("*.json"))
        assert len(files) == 2 and all(KEY not in f.read_text() and "base64" not in f.read_text() for f in files)
        replay = make(srv, prompts, tmp_path, monkeypatch, cache="replay")
        assert replay.ask(EchoQuery("beta", img), Counter()) == "beta"
        from avos_plugins.litellm_llm.client import CacheMiss

        with pytest.raises(CacheMiss, match="replay"):
            replay.ask(EchoQuery("gamma", img), Counter())
        assert srv.count == 2
        off = make(srv, prompts, tmp_path, monkeypatch, cache="off", cache_dir=str(tmp_path / "nocache"))
        off.ask(EchoQuery("beta", img), Counter())
        assert srv.count == 3 and not (tmp_path / "nocache").exists()
        with pytest.raises(AvosError, match="does not exist"):
            make(srv, prompts, tmp_path, monkeypatch, cache="replay", cache_dir=str(tmp_path / "nocache"))


def test_start_up_and_template_errors_name_the_problem(prompts, tmp_path, monkeypatch):
    monkeypatch.delenv("AVOS_UNSET_KEY_VAR", raising=False)
    node = {"name": "litellm", "model": "openai/gpt-4o", "api_key_env": "AVOS_UNSET_KEY_VAR", "prompts_dir": str(prompts)}
    with pytest.raises(AvosError, match="AVOS_UNSET_KEY_VAR is not set"):
        build("llm", OmegaConf.create(node), "llm").check_ready()
    with pytest.raises(AvosError, match="llm.cache='sometimes'; valid: on, replay, off"):
        build("llm", OmegaConf.create(dict(node, cache="sometimes")), "llm")
    with pytest.raises(AvosError, match="api_key"):
        build("llm", OmegaConf.create(dict(node, extra={"api_key": "x"})), "llm")
    monkeypatch.setenv("AVOS_UNSET_KEY_VAR", "sk-some-key")
    with pytest.raises(AvosError, match="llm.model='opnai/gpt-4o': litellm does not know this provider"):
        build("llm", OmegaConf.create(dict(node, model="opnai/gpt-4o")), "llm").check_ready()
    with word_server() as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch)

        class Bad(EchoQuery):
            kind = "llm_test_bad"

        class Unknown(EchoQuery):
            kind = "llm_test_nope"

        with pytest.raises(AvosError, match=r"llm_test_bad.txt uses \$missing.*valid: \$word"):
            llm.ask(Bad(), Counter())
        with pytest.raises(AvosError, match="no prompt template llm_test_nope.txt"):
            llm.ask(Unknown(), Counter())
        assert srv.count == 0


def test_one_client_serves_many_threads(prompts, tmp_path, monkeypatch):
    with word_server(latency_s=0.3) as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch)
        words = ["alpha", "beta", "gamma"] * 4
        out, counters = [None] * len(words), [Counter() for _ in words]

        def work(i):
            out[i] = llm.ask(EchoQuery(words[i]), counters[i])

        t0 = time.monotonic()
        threads = [threading.Thread(target=work, args=(i,)) for i in range(len(words))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.monotonic() - t0
    assert out == words
    assert all(c["llm_requests"] == 1 for c in counters)
    assert llm.totals["requests"] == len(words)
    assert llm.totals["prompt_tokens"] == sum(c["llm_prompt_tokens"] for c in counters)
    assert wall < 0.3 * len(words) / 2, f"requests did not overlap ({wall:.2f}s)"


def test_server_without_key_never_gets_the_openai_key(prompts, tmp_path, monkeypatch):
    monkeypatch.setenv("OPENAI_API_KEY", KEY)
    with OpenAIServer(lambda body: "<think>alpha? or beta...</think>\nBeta") as srv:
        llm = make(srv, prompts, tmp_path, monkeypatch, api_key_env="")
        assert llm.ask(EchoQuery("beta"), Counter()) == "beta"  # the reasoning block is not parsed
        assert KEY not in json.dumps(srv.requests[0].headers) and srv.requests[0].headers["authorization"] != ""


def test_retry_after_formats():
    import email.utils

    from avos_plugins.litellm_llm.client import _retry_after

    def exc(headers):
        return type("E", (Exception,), {"response": type("R", (), {"headers": headers})()})()

    assert _retry_after(exc({"retry-after": "3"})) == 3.0
    assert _retry_after(exc({"retry-after-ms": "250", "retry-after": "9"})) == 0.25
    when = email.utils.formatdate(time.time() + 30, usegmt=True)
    assert 25 <= _retry_after(exc({"retry-after": when})) <= 31
    assert _retry_after(exc({})) is None and _retry_after(Exception()) is None
