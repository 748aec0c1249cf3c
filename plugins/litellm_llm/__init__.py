"""Real MLLMs through litellm: `llm=litellm` (any model string), `llm=gpt4o`, `llm=qwen_vl_max`,
`llm=glm_4v_plus`, `llm=local`; and the Table 4-style summary of an MLLM sweep (docs/llm.md)."""
from __future__ import annotations

from avos_core.hookspecs import hookimpl

from avos_plugins.litellm_llm.client import LiteLLM


@hookimpl
def register_llms(register):
    register(LiteLLM)


@hookimpl
def summarize_sweep(sweep_dir, runs):
    from avos_plugins.litellm_llm.sweep import write_llm_summary

    write_llm_summary(sweep_dir, runs)
