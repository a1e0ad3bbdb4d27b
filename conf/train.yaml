# Root config of training the DDPG gain tuner. By default it learns a gain schedule: Eq. 26 less
# the chattering the gains cause, a decision every 10 control steps (env=schedule), on 10 s
# episodes of the evaluation's setting (Eq. 28 fed forward, sensor noise) with randomized
# starts and noise scales. experiment=paper_training is the paper's own setting (Eq. 26 alone,
# every control step, no disturbance, the start on the helix): it learns a constant.
defaults:
  - /schema@_here_: train
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller: iismc
  - sim: train_randomized
  - env: schedule
  - trainer: ddpg
  - mlflow: local
  - executor: local
  - experiment: null

seed: 0
compensation: feedforward
