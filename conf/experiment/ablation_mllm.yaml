# @package _global_
# Table 4: PRPSearcher under the paper's three MLLMs (avos +experiment=ablation_mllm).
# Needs OPENAI_API_KEY, DASHSCOPE_API_KEY and ZHIPUAI_API_KEY; without them the sweep refuses
# to start and lists the missing variables. Summary: summary.md (core) and llm_summary.md.
defaults:
  - override /agent: prpsearcher
  # the sweep replaces it per job; set here so that llm.* fields (llm.budget_usd=...) are known on the command line
  - override /llm: gpt4o

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      llm: gpt4o,qwen_vl_max,glm_4v_plus
  callbacks:
    llm_keys:
      _target_: avos_plugins.litellm_llm.sweep.RequireKeys
