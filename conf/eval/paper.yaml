# Evaluation over noise seeds (the paper reports one run; 10 seeds give mean and spread).
defaults:
  - /schema/eval@_here_: eval
  - _self_

seeds: 10   # a count (seeds 0 ... n-1) or a list, e.g. [0, 7, 42]
transient_s: null   # [s] pose RMS and chattering also over t < transient_s and the rest; null: 2 s
chunks: 1  # eval: split the seeds into this many chunks run in parallel (100,000 seeds: e.g. 8)
# where the chunks run: local (this machine's processes) | ray (the cluster RAY_ADDRESS names) |
# slurm (a SLURM job array, submitted by submitit) | local_submitit (those jobs on this machine)
executor: local
submitit: {}  # slurm, local_submitit: job parameters, e.g. +eval.submitit.slurm_partition=cpu, +eval.submitit.mem_gb=4
