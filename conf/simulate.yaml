# Root config of `auvctl simulate` and `auvctl.simulate()`: one closed-loop episode.
defaults:
  - /schema@_here_: simulate
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller: iismc
  - sim: eval
  - mlflow: local
  - executor: local
  - experiment: null   # a preset from experiment/, applied last

seed: 0                     # noise seed
compensation: feedforward   # what the control law knows of tau_d: feedforward (the paper) | none | observer
