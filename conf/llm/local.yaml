# A local OpenAI-compatible server: vLLM (:8000/v1, the default here), llama.cpp's llama-server
# (:8080/v1) or Ollama (:11434/v1). Set llm.model=openai/<served model name>. No key is sent
# unless llm.api_key_env names a variable (e.g. vLLM started with --api-key).
name: litellm
model: openai/Qwen/Qwen2.5-VL-7B-Instruct
api_base: http://127.0.0.1:8000/v1
api_key_env: ""
temperature: 0.0
max_tokens: 300
image_max_side: 640
max_reasks: 2
timeout_s: 120.0
cache: "on"
