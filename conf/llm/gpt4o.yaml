# GPT-4o through OpenAI's API (the paper's main model); key from OPENAI_API_KEY.
name: litellm
model: openai/gpt-4o
api_base: null
api_key_env: OPENAI_API_KEY
temperature: 0.0
max_tokens: 300
image_max_side: 640
max_reasks: 2
cache: "on"
