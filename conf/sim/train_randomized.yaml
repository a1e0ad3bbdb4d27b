# Training episode of 10 s starting off the helix: each episode's start drawn within the spreads
# of experiment=randomized_start (up to 0.2 m, 0.1 rad roll/pitch, 0.2 rad yaw, 0.1 m/s and rad/s).
defaults:
  - train
  - _self_

eta0_spread: [0.2, 0.2, 0.2, 0.1, 0.1, 0.2]
nu0_spread: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
