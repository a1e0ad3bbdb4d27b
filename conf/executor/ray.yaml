# Ray: `pip install "auvctl[ray]"`, then e.g.
#   auvctl sweep executor=ray executor.ray.address=auto mlflow.tracking_uri=http://HOST:5000 controller.lam=1,5,10
#   auvctl eval executor=ray eval.seeds=100000 eval.chunks=32
# One Ray task (one CPU) per multirun job, eval chunk, front generation share or tune worker.
# address null: the cluster RAY_ADDRESS names, else a Ray started on this machine for the
# command; "auto" joins the cluster this machine belongs to (`ray start --head`). Any other key
# is a keyword of ray.init (+executor.ray.namespace=x). A job's or a tune worker's runs go to a
# tracking server every node reaches (`mlflow server`: auvctl refuses a sqlite store there); a
# chunk returns its statistics to auvctl, which logs them. The workers need auvctl installed and
# runs/ on a file system this machine sees at the same absolute path (each job writes its
# result.json there). A task whose worker dies runs again (Ray's retries, 3): a lost job
# attempt's run is ended KILLED, with the reason.
defaults:
  - /schema/executor@_here_: executor
  - _self_

name: ray
ray:
  address: null
