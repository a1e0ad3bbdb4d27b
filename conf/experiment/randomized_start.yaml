# @package _global_
# The paper's setting (Eq. 28 fed forward, sensor noise, 20 s), but each seed starts off the
# helix: a pose offset of up to 0.2 m in x, y, z, 0.1 rad in roll and pitch, 0.2 rad in yaw, and
# a velocity offset of up to 0.1 m/s and 0.1 rad/s, uniform, drawn from the seed (the same for
# every controller evaluated on that seed). The start is what a gain schedule can exploit.
defaults:
  - override /disturbance: paper
  - override /noise: paper
  - override /sim: eval

compensation: feedforward
sim:
  eta0_spread: [0.2, 0.2, 0.2, 0.1, 0.1, 0.2]
  nu0_spread: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
