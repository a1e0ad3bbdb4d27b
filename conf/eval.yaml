# Root config of `auvctl eval`: one controller over eval.seeds noise seeds on the evaluation scenario.
defaults:
  - /schema@_here_: eval
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller: iismc
  - sim: eval
  - eval: paper
  - mlflow: local
  - executor: local
  - experiment: null

seed: 0
compensation: feedforward
