# SLURM through submitit: `pip install "auvctl[slurm]"`, then e.g.
#   auvctl sweep hydra/launcher=slurm hydra.launcher.partition=cpu \
#       mlflow.tracking_uri=http://HOST:5000 controller.lam=1,5,10
# Each job is a SLURM task; its run goes to the tracking server, which every node must reach
# (`mlflow server --host 0.0.0.0 --backend-store-uri sqlite:///mlflow.db` on one machine:
# sqlite on a shared file system is unsafe, so auvctl refuses it with this launcher).
# The fields are those of hydra-submitit-launcher's SlurmQueueConf (1.2).
_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
timeout_min: 60
cpus_per_task: 2          # numba and torch use one thread per job; 2 leaves room for I/O
gpus_per_node: null
tasks_per_node: 1
mem_gb: 4
nodes: 1
name: auvctl-${hydra.job.name}
stderr_to_stdout: false
partition: null
qos: null
comment: null
constraint: null
exclude: null
gres: null
cpus_per_gpu: null
gpus_per_task: null
mem_per_gpu: null
mem_per_cpu: null
account: null
signal_delay_s: 120
max_num_timeout: 0
additional_parameters: {}
array_parallelism: 256    # jobs running at once
setup: null               # shell lines run before each job, e.g. ["source ~/venv/bin/activate"]
