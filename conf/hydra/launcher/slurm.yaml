# SLURM through hydra-submitit-launcher (pip install 'avos[submitit]'): every sweep member (a
# method of +experiment=main_table, a value of an ablation) is one SLURM job on one node, whose
# episodes run in runner.workers processes there; the driver waits for the jobs and writes the
# sweep summary. Set partition/account for your cluster; see docs/scaling.md.
defaults:
  - submitit_slurm
  - _self_

partition: null
account: null
nodes: 1
tasks_per_node: 1
cpus_per_task: 32  # pass runner.workers=32 too: episodes run in that many processes on the node
mem_gb: 48  # a worker holds about 1.5 GB (docs/scaling.md)
timeout_min: 240  # 605 episodes x 2.8 CPU-s / 32 workers is about 1 min; LLM latency is what takes hours
array_parallelism: 32  # jobs running at once (the main table has 9, the ablations 3 to 5)
max_num_timeout: 3  # a job killed at its time limit is requeued and resumes its run dir
setup: []  # shell lines run before each job, e.g. ["source ~/avos/.venv/bin/activate"]
