# submitit's local executor: `pip install "auvctl[slurm]"`, then e.g.
#   auvctl sweep hydra/launcher=local_submitit controller.lam=1,5,10
# Each job runs in a process of its own on this machine, its output in the sweep folder's
# .submitit/<job id>/ (not on the terminal). The executor starts every job of the sweep at once
# (there is no bound like SLURM's array_parallelism): keep such sweeps to about as many jobs as
# cores, or bound them with `auvctl sweep --jobs N` (joblib). Any store works, the local sqlite
# one included (created before the jobs start). The plugin's own hydra/launcher=submitit_local
# is the same launcher with its defaults (a job stopped after 60 min); a preset of that name
# here would be validated against the plugin's schema of that name (deprecated in Hydra).
# The fields are those of hydra-submitit-launcher's LocalQueueConf (1.2).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 1440         # submitit stops a job that runs longer (60 by default: too short for a train job)
cpus_per_task: null       # (the local executor reserves nothing)
gpus_per_node: null
tasks_per_node: 1         # one process per job: more would run the job twice over
mem_gb: null
nodes: 1
name: auvctl-${hydra.job.name}
stderr_to_stdout: false
