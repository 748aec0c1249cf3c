# Episode runner (avos_core.config.RunnerConfig); every field is documented in docs/configuration.md.
protocol: strict
success_radius: 20.0
step_limit: null
workers: 1
concurrency: 1
progress: true
save_trace: true
dump_visuals: false
max_episode_errors: null
retry_errors: false
max_fallback_share: 0.5
backend: local
ray:  # used with backend: ray (plugins/ray_backend, docs/scaling.md)
  address: null
  num_cpus: 1.0
  num_gpus: 0.0
  memory_mb: null
  connect_timeout_s: 15.0
  max_retries: 2
  object_store_mb: 256
  runtime_env: null
