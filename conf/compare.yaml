# Root config of `auvctl compare`: the controllers below under identical conditions (same seeds).
# Add one: +controller@controllers.smc_tanh=smc controllers.smc_tanh.switching=tanh
defaults:
  - /schema@_here_: compare
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller@controllers.smc: smc
  - controller@controllers.iismc: iismc
  - controller@controllers.diismc: diismc
  - sim: eval
  - eval: paper
  - mlflow: local
  - executor: local
  - experiment: null

seed: 0
compensation: feedforward
baseline: smc   # improvements are measured against this controller
