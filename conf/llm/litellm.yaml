# Any model litellm can reach: set llm.model (provider/model), llm.api_base and llm.api_key_env.
# Every field is documented in docs/llm.md.
name: litellm
model: openai/gpt-4o
api_base: null
api_key_env: OPENAI_API_KEY
temperature: 0.0
max_tokens: 300
image_max_side: 640
jpeg_quality: 90
max_reasks: 2
timeout_s: 60.0
max_retries: 4
budget_usd: null
max_calls: null
cache: "on"
cache_dir: ""
