# Root config of training the DDPG gain tuner: 10 s episodes without disturbance (the paper's
# training setting), sensor noise on, the IISMC law whose six parameters the agent sets.
defaults:
  - /schema@_here_: train
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: none
  - noise: paper
  - controller: iismc
  - sim: train
  - env: paper
  - trainer: ddpg
  - mlflow: local
  - experiment: null

seed: 0
compensation: feedforward
