# @package _global_
# The paper's setting (Sec. 4, Table 4): Eq. 28 disturbance known to the control law (fed
# forward, Eq. 15), sensor noise, one 20 s helix period.
defaults:
  - override /disturbance: paper
  - override /noise: paper
  - override /sim: eval

compensation: feedforward
