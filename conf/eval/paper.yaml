# Evaluation over noise seeds (the paper reports one run; 10 seeds give mean and spread).
defaults:
  - /schema/eval@_here_: eval
  - _self_

seeds: 10   # a count (seeds 0 ... n-1) or a list, e.g. [0, 7, 42]
transient_s: null   # [s] pose RMS and chattering also over t < transient_s and the rest; null: 2 s
# eval: split the seeds into this many chunks run in parallel (100,000 seeds: e.g. 8), where
# `executor` runs them: executor=local (this machine's processes, the default), ray, slurm, local_submitit
chunks: 1
