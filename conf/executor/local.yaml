# Where the command's parallel work runs: processes of this machine (the default).
#   auvctl sweep controller.lam=1,5,10 --jobs 3      (executor.jobs=3: the jobs three at once)
#   auvctl eval eval.seeds=100000 eval.chunks=8      (the chunks in 8 processes)
# A multirun's jobs run one after the other in the auvctl process (jobs: 1), or in that many
# worker processes; an eval's chunks and a front's generation shares in fresh processes, at
# most one a core; tune's workers in processes forked from auvctl. Any store works.
defaults:
  - /schema/executor@_here_: executor
  - _self_

name: local
jobs: 1
