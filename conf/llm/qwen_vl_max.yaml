# Qwen-VL-Max through DashScope's OpenAI-compatible endpoint (international region, as in the paper);
# key from DASHSCOPE_API_KEY. Mainland-China accounts: llm.api_base=https://dashscope.aliyuncs.com/compatible-mode/v1
# litellm's cost map has no price for it: set llm.input_cost_per_token / llm.output_cost_per_token to track cost.
name: litellm
model: dashscope/qwen-vl-max
api_base: https://dashscope-intl.aliyuncs.com/compatible-mode/v1
api_key_env: DASHSCOPE_API_KEY
temperature: 0.0
max_tokens: 300
image_max_side: 640
max_reasks: 2
cache: "on"
