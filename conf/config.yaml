# The default experiment (`make run`): PRPSearcher with the offline reasoner on citysim's 605-task set.
defaults:
  - simulator: citysim
  - dataset: citysim_605
  - agent: prpsearcher
  - segmenter: gt
  - llm: offline
  - runner: default
  - _self_

seed: 0

hydra:
  run:
    dir: outputs/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${agent.name}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${hydra.job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        # paths and URLs would nest job folders, an id list would make a name too long for the file
        # system (every job of a sweep shares it); result-neutral options do not name a job
        exclude_keys: [hydra.run.dir, hydra.sweep.dir, runner.workers, runner.concurrency, runner.progress,
                       runner.backend, runner.ray.address, runner.ray.num_cpus, runner.ray.num_gpus, runner.ray.memory_mb,
                       llm.api_base, llm.cache_dir, dataset.cache_dir, dataset.path, dataset.ids]
  callbacks:
    sweep_summary:
      _target_: avos_core.sweep.SweepSummary
  help:
    app_name: avos
    header: |
      avos: Aerial Visual Object Search experiments (CityAVOS, PRPSearcher, baselines).
      Pick one option per group with group=option, any field with key=value,
      an experiment with +experiment=NAME, a sweep with -m. Docs: docs/cli.md, docs/configuration.md.
    footer: |
      Examples:
        avos agent=re dataset.limit=5
        avos -m agent=re,prpsearcher dataset.limit=20
        avos +experiment=ablation_theta
