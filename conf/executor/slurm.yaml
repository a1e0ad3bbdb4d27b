# SLURM through submitit: `pip install "auvctl[slurm]"`, then, on a login node, e.g.
#   auvctl sweep executor=slurm +executor.submitit.slurm_partition=cpu \
#       mlflow.tracking_uri=http://HOST:5000 controller.lam=1,5,10
#   auvctl eval executor=slurm eval.seeds=100000 eval.chunks=8
# A multirun's jobs, an eval's chunks (or a front's generation shares), or tune's workers (each
# its share of the trials), as one SLURM job array, submitted from this machine; their pickles
# and logs in runs/submitit/<stamp>/, a folder the nodes must share. A job's or a tune worker's
# runs go to a tracking server every node reaches (`mlflow server --host 0.0.0.0
# --backend-store-uri sqlite:///mlflow.db` on one machine: sqlite on a shared file system is
# unsafe, so auvctl refuses it here); a chunk returns its statistics to auvctl. The job
# parameters are submitit's (AutoExecutor names): slurm_partition, slurm_account, slurm_qos,
# slurm_constraint, slurm_array_parallelism, slurm_setup (shell lines run before each job, e.g.
# ["source ~/venv/bin/activate"]), ...; a null drops one.
defaults:
  - /schema/executor@_here_: executor
  - _self_

name: slurm
submitit:
  timeout_min: 60
  # A job is one process computing (numba and torch on one thread) beside its tracking process and
  # figure renderers, which mostly wait: one CPU each. Memory measured 2026-12-24: a sweep job's
  # processes together peak at ~1.0 GB resident (eval --controller diismc, 10 seeds; shared pages
  # counted in each), a chunk's at 255-541 MB (20 s episodes, any seed count): 2 GB leaves room.
  cpus_per_task: 1
  mem_gb: 2
