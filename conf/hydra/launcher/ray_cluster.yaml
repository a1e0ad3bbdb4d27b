# Ray: `pip install "auvctl[ray]"`, then e.g.
#   auvctl sweep hydra/launcher=ray_cluster hydra.launcher.ray.init.address=auto \
#       mlflow.tracking_uri=http://HOST:5000 controller.lam=1,5,10
# address null starts a Ray instance on this machine; "auto" joins the cluster this machine
# belongs to (`ray start --head` / `ray start --address=...`). Runs go to the tracking server,
# which every worker must reach (`mlflow server`; auvctl refuses a sqlite store here).
# The workers need auvctl installed and the sweep folder (runs/multirun) on a file system
# this machine sees, at the same absolute path: each job writes its result.json there.
# Ray's options that the preset leaves out are added as e.g. +hydra.launcher.ray.init.namespace=x.
# A job whose worker dies runs again (Ray's max_retries, 3): the lost attempt's run is ended
# KILLED, with the reason, once the launcher returns (max_retries=0 aborts the sweep).
# The fields are those of hydra-ray-launcher's RayLauncherConf (1.2).
_target_: hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher
ray:
  init:
    address: null
    # hydra-ray-launcher sets object_store_memory (75 MB) unless the key is here, and ray.init
    # refuses any value when it joins a running cluster (address=auto or HOST:PORT): null lets
    # Ray size it (a local instance) or keep the cluster's own
    object_store_memory: null
  remote:
    num_cpus: 1            # one core per job (numba and torch run single-threaded here)
