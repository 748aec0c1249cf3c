"""The `litellm` LLM: typed queries answered by any chat MLLM that litellm can reach.

One `LiteLLM` instance serves every concurrent episode of a worker: per-episode bookkeeping
goes into the `counters` the caller passes; run-wide totals (for the budget) sit behind a
lock. Transport faults are retried here, not in litellm or the OpenAI SDK, so that each
retry is counted and Retry-After is honoured.
"""
from __future__ import annotations

import email.utils
import logging
import os
import random
import re
import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

from avos_core.config import TIMEOUT, InvalidConfig, check_ranges, one_of, result_neutral
from avos_core.errors import AvosError, BudgetExceeded
from avos_core.interfaces import LLM
from avos_core.queries import ParseError, Query

from avos_plugins.litellm_llm.cache import MODES, DiskCache, default_dir
from avos_plugins.litellm_llm.messages import Templates, cache_key, prompt_dirs, user_message

# Sent as the key to servers that need none: the OpenAI SDK insists on one, and without an
# explicit value litellm would fall back to OPENAI_API_KEY and hand a real key to a local server.
NO_KEY = "avos-no-key"
REASK = ("Your previous answer could not be used: {error}. Answer the original question again, "
         "following its answer format exactly and adding nothing else.")
_THINK = re.compile(r"<think>.*?</think>", re.S | re.I)
_FORBIDDEN_EXTRA = ("api_key", "messages", "model", "stream", "num_retries", "max_retries")
_litellm_lock = threading.Lock()
_litellm_mod: Any = None


def _litellm() -> Any:
    """litellm, imported on first use (it takes seconds) with the offline cost map and no telemetry."""
    global _litellm_mod
    with _litellm_lock:
        if _litellm_mod is None:
            os.environ.setdefault("LITELLM_LOCAL_MODEL_COST_MAP", "True")
            import litellm

            litellm.suppress_debug_info = True
            # litellm logs every call at INFO; under Hydra's root INFO logger that floods the console and run log
            for name in ("LiteLLM", "LiteLLM Router", "LiteLLM Proxy", "httpx"):
                logging.getLogger(name).setLevel(logging.WARNING)
            litellm.telemetry = False
            litellm.drop_params = True  # a provider that lacks e.g. temperature gets the request without it
            _litellm_mod = litellm
    return _litellm_mod


class LLMUnavailable(RuntimeError):
    """The provider could not be reached (or kept failing) after every retry: the episode is an error."""


class LLMRequestError(RuntimeError):
    """The provider refused the request (bad request, auth, unknown model): retrying will not help."""


class CacheMiss(RuntimeError):
    """``llm.cache=replay`` and the request is not in the cache."""


@dataclass
class LiteLLMConfig:
    """Options of the litellm MLLM client."""

    model: str = "openai/gpt-4o"  # litellm model string, provider/model (openai/..., dashscope/..., ollama/...)
    api_base: Optional[str] = result_neutral(None)  # endpoint URL; None: the provider's default
    api_key_env: str = result_neutral("OPENAI_API_KEY")  # environment variable holding the key; "" = no key
    temperature: float = 0.0  # sampling temperature (0: as reproducible as the provider allows)
    max_tokens: int = 300  # completion token limit per answer
    image_max_side: int = 640  # images are shrunk so their longer side is at most this (pixels); 0 = as is
    jpeg_quality: int = 90  # JPEG quality of the images sent (1..100)
    max_reasks: int = 2  # re-asks after an unparseable answer before the query's fallback (3 attempts)
    timeout_s: float = result_neutral(60.0)  # per request; a slower answer counts as a transport fault
    max_retries: int = result_neutral(4)  # transport retries per request (timeouts, 429, 5xx, dropped connections)
    retry_backoff_s: float = result_neutral(1.0)  # first retry wait, doubled each retry (with jitter)
    retry_backoff_max_s: float = result_neutral(30.0)  # cap of a retry wait, Retry-After included
    budget_usd: Optional[float] = result_neutral(None)  # stop the run cleanly once this much is spent
    max_calls: Optional[int] = result_neutral(None)  # stop the run cleanly after this many HTTP requests
    input_cost_per_token: Optional[float] = result_neutral(None)  # USD; overrides litellm's cost map
    output_cost_per_token: Optional[float] = result_neutral(None)  # USD; overrides litellm's cost map
    cache: str = one_of("on", MODES, affects_results=False)  # on: read and write; replay: read only, a miss is an error; off
    cache_dir: str = result_neutral("")  # "" = $AVOS_LLM_CACHE or ~/.cache/avos/llm
    prompts_dir: str = ""  # a directory searched before the config dirs' prompts/ for <kind>.txt templates
    extra: dict[str, Any] = field(default_factory=dict)  # more litellm.completion arguments (e.g. top_p, seed)

    def validate(self) -> None:
        bad = sorted(set(self.extra) & set(_FORBIDDEN_EXTRA))
        if bad:
            # the value is left out of the message: it may hold a secret
            raise InvalidConfig("extra", ..., f"litellm.completion arguments other than {', '.join(_FORBIDDEN_EXTRA)}",
                                f"must not set {', '.join(bad)} (keys come from llm.api_key_env only; "
                                "retries from llm.max_retries)")
        seconds, usd = ">= 0 (seconds)", ">= 0 (USD) or null"
        check_ranges(self, {
            "temperature": (0, 2, "0..2 (OpenAI's range; a provider may accept less)"),
            "max_tokens": (1, None, ">= 1"), "image_max_side": (0, None, ">= 0 (pixels; 0: as is)"),
            "jpeg_quality": (1, 100, "1..100"), "max_reasks": (0, None, ">= 0"),
            "timeout_s": TIMEOUT, "max_retries": (0, None, ">= 0"),
            "retry_backoff_s": (0, None, seconds), "retry_backoff_max_s": (0, None, seconds),
            "budget_usd": (0, None, usd), "max_calls": (0, None, ">= 0 or null"),
            "input_cost_per_token": (0, None, usd), "output_cost_per_token": (0, None, usd)})


class LiteLLM(LLM):
    """Renders a `Query` with its template, sends text + images through litellm, parses the answer."""

    name = "litellm"
    Config = LiteLLMConfig

    def __init__(self, cfg: LiteLLMConfig):
        super().__init__(cfg)
        self.templates = Templates(prompt_dirs(cfg.prompts_dir))
        self.cache = DiskCache(Path(cfg.cache_dir) if cfg.cache_dir else default_dir(), cfg.model)
        self.params = {"temperature": cfg.temperature, "max_tokens": cfg.max_tokens, **cfg.extra}
        self._lock = threading.Lock()
        self.totals: Counter = Counter()  # run-wide (this worker): requests, cost_usd, tokens
        self._budget_said = False

    # -- start-up ---------------------------------------------------------------------------
    def _key(self) -> str:
        if not self.cfg.api_key_env:
            return NO_KEY
        return os.environ.get(self.cfg.api_key_env, "")

    def check_ready(self) -> None:
        c = self.cfg
        if c.api_key_env and not os.environ.get(c.api_key_env):
            raise AvosError(f"llm {c.model}: environment variable {c.api_key_env} is not set "
                            f"(the API key is read from it; set llm.api_key_env=\"\" for a server without keys)")
        if c.cache == "replay" and not self.cache.dir.is_dir():
            raise AvosError(f"llm.cache=replay but the cache {self.cache.dir} does not exist "
                            "(run once with llm.cache=on, or point llm.cache_dir at the cache)")
        if c.cache != "replay":  # a replay never reaches litellm: do not pay its import
            try:
                _litellm().get_llm_provider(c.model, api_base=c.api_base)
            except Exception:
                raise AvosError(f"llm.model={c.model!r}: litellm does not know this provider; write provider/model, "
                                "e.g. openai/gpt-4o, dashscope/qwen-vl-max, ollama/llava, openai/<name> for an "
                                "OpenAI-compatible server (https://docs.litellm.ai/docs/providers)") from None
        if c.budget_usd is not None and (c.input_cost_per_token is None or c.output_cost_per_token is None):
            try:
                _litellm().get_model_info(c.model)
            except Exception:
                raise AvosError(f"llm.budget_usd is set but litellm's cost map has no price for {c.model}; "
                                "set llm.input_cost_per_token and llm.output_cost_per_token") from None

    # -- the query loop ---------------------------------------------------------------------
    def ask(self, query: Query, counters: Counter) -> Any:
        counters["llm_calls"] += 1
        counters[f"llm_calls_{query.kind}"] += 1
        prompt = self.templates.render(query)
        messages = [user_message(prompt, query.images(), self.cfg.image_max_side, self.cfg.jpeg_quality)]
        for attempt in range(self.cfg.max_reasks + 1):
            if attempt:
                counters["llm_reasks"] += 1
            text = self._complete(messages, counters)
            try:
                return query.parse(_THINK.sub("", text).strip())
            except ParseError as exc:
                messages = messages + [{"role": "assistant", "content": text},
                                       {"role": "user", "content": REASK.format(error=str(exc) or "no usable answer")}]
        counters["llm_fallbacks"] += 1
        return query.fallback()

    def _complete(self, messages: list[dict[str, Any]], counters: Counter) -> str:
        key = cache_key(self.cfg.model, self.params, messages)
        if self.cfg.cache != "off":
            hit = self.cache.get(key)
            if hit is not None:
                counters["llm_cache_hits"] += 1
                return str(hit["text"])
            if self.cfg.cache == "replay":
                raise CacheMiss(f"llm.cache=replay: no cached answer for this {self.cfg.model} request "
                                f"(key {key[:16]}) in {self.cache.dir}")
        text, usage, cost = self._request(messages, counters)
        if self.cfg.cache == "on":
            self.cache.put(key, {"model": self.cfg.model, "text": text, "usage": usage, "cost_usd": cost})
        return text

    def _reserve(self) -> None:
        """Count one request against the run's limits, or stop the run when they are used up."""
        c = self.cfg
        with self._lock:
            why = None
            if c.max_calls is not None and self.totals["requests"] >= c.max_calls:
                why = f"llm.max_calls={c.max_calls} reached"
            elif c.budget_usd is not None and self.totals["cost_usd"] >= c.budget_usd:
                why = f"llm.budget_usd={c.budget_usd} reached (spent {self.totals['cost_usd']:.4f} USD)"
            if why is None:
                self.totals["requests"] += 1
                return
            if not self._budget_said:  # the runner stops silently on BudgetExceeded: say why, once
                self._budget_said = True
                print(f"avos: {why}; stopping the run (finished episodes are kept, episodes in flight are "
                      "not recorded)", file=sys.stderr)
        raise BudgetExceeded(why)

    def _request(self, messages: list[dict[str, Any]], counters: Counter) -> tuple[str, dict[str, int], Optional[float]]:
        litellm = _litellm()
        c = self.cfg
        key = self._key()
        kwargs = dict(self.params, model=c.model, messages=messages, api_key=key, timeout=c.timeout_s, max_retries=0)
        if c.api_base:
            kwargs["api_base"] = c.api_base
        last = ""
        for attempt in range(c.max_retries + 1):
            self._reserve()
            counters["llm_requests"] += 1
            try:
                resp = litellm.completion(**kwargs)
            except Exception as exc:
                status = getattr(exc, "status_code", None)
                last = _scrub(f"{type(exc).__name__}" + (f" {status}" if status else "") + f": {exc}", key)
                if not _retryable(litellm, exc):
                    raise LLMRequestError(f"llm {c.model} refused the request: {last}") from None
                if attempt == c.max_retries:
                    break
                counters["llm_transport_retries"] += 1
                time.sleep(self._wait(attempt, _retry_after(exc)))
                continue
            return self._account(resp, counters)
        raise LLMUnavailable(f"llm {c.model} unreachable after {c.max_retries + 1} attempts; last: {last.splitlines()[0][:300]}")

    def _wait(self, attempt: int, retry_after: Optional[float]) -> float:
        backoff = self.cfg.retry_backoff_s * (2 ** attempt) * (0.5 + random.random() / 2)
        if retry_after is not None:
            backoff = max(backoff, retry_after)  # a server's Retry-After is a floor, never shortened by jitter
        return min(backoff, self.cfg.retry_backoff_max_s)

    def _account(self, resp: Any, counters: Counter) -> tuple[str, dict[str, int], Optional[float]]:
        c = self.cfg
        choice = resp.choices[0] if getattr(resp, "choices", None) else None
        text = (getattr(choice.message, "content", None) if choice is not None else None) or ""
        u = getattr(resp, "usage", None)
        usage = {"prompt_tokens": int(getattr(u, "prompt_tokens", 0) or 0),
                 "completion_tokens": int(getattr(u, "completion_tokens", 0) or 0)}
        cost: Optional[float]
        if c.input_cost_per_token is not None and c.output_cost_per_token is not None:
            cost = usage["prompt_tokens"] * c.input_cost_per_token + usage["completion_tokens"] * c.output_cost_per_token
        else:
            cost = (getattr(resp, "_hidden_params", None) or {}).get("response_cost")
            if cost is None:
                try:
                    cost = float(_litellm().completion_cost(completion_response=resp, model=c.model))
                except Exception:
                    cost = None
        counters["llm_prompt_tokens"] += usage["prompt_tokens"]
        counters["llm_completion_tokens"] += usage["completion_tokens"]
        if cost is None:
            counters["llm_cost_unknown"] += 1
        else:
            counters["llm_cost_usd"] += float(cost)
        with self._lock:
            self.totals["cost_usd"] += float(cost or 0.0)
            self.totals["prompt_tokens"] += usage["prompt_tokens"]
            self.totals["completion_tokens"] += usage["completion_tokens"]
        return str(text), usage, (None if cost is None else float(cost))


def _retryable(litellm: Any, exc: BaseException) -> bool:
    """Timeouts, dropped connections, 408/409/429 and 5xx are worth retrying; other refusals are not."""
    if isinstance(exc, (litellm.Timeout, litellm.APIConnectionError, litellm.RateLimitError,
                        litellm.InternalServerError, litellm.ServiceUnavailableError)):
        return True
    if isinstance(exc, (litellm.BadRequestError, litellm.AuthenticationError, litellm.PermissionDeniedError,
                        litellm.NotFoundError)):
        return False
    status = getattr(exc, "status_code", None)
    if isinstance(exc, litellm.APIError):
        return status is None or status in (408, 409, 429) or int(status) >= 500
    return False


def _retry_after(exc: BaseException) -> Optional[float]:
    """Seconds from a Retry-After (or retry-after-ms) header of the failed response, if any."""
    resp = getattr(exc, "response", None)
    headers = getattr(resp, "headers", None)
    if not headers:
        return None
    ms = headers.get("retry-after-ms")
    if ms:
        try:
            return max(0.0, float(ms) / 1000.0)
        except ValueError:
            pass
    raw = headers.get("retry-after")
    if not raw:
        return None
    try:
        return max(0.0, float(raw))
    except ValueError:
        try:
            when = email.utils.parsedate_to_datetime(raw)
        except (TypeError, ValueError):
            return None
        return max(0.0, when.timestamp() - time.time())


def _scrub(text: str, key: str) -> str:
    # a very short "key" (a test value like "x") would blank ordinary letters; real keys are long
    return text.replace(key, "***") if key and key != NO_KEY and len(key) >= 8 else text
