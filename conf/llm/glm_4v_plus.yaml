# GLM-4V-Plus through Zhipu's OpenAI-compatible endpoint (open.bigmodel.cn, as in the paper);
# key from ZHIPUAI_API_KEY. litellm's cost map has no price for it (see docs/llm.md).
name: litellm
model: openai/glm-4v-plus
api_base: https://open.bigmodel.cn/api/paas/v4
api_key_env: ZHIPUAI_API_KEY
temperature: 0.0
max_tokens: 300
image_max_side: 640
max_reasks: 2
cache: "on"
