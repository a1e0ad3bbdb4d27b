# submitit's local executor: `pip install "auvctl[slurm]"`, then e.g.
#   auvctl sweep executor=local_submitit controller.lam=1,5,10
# The SLURM path without a cluster: the same submitit jobs, as processes of this machine (each
# job's output in runs/submitit/<stamp>/, not on the terminal), ended when auvctl ends. Every job
# starts at once (nothing like SLURM's array parallelism): keep such sweeps to about as many jobs
# as cores, or use executor=local --jobs N. Any store works, the local sqlite one included.
defaults:
  - /schema/executor@_here_: executor
  - _self_

name: local_submitit
submitit:
  timeout_min: 1440    # submitit stops a job that runs longer
