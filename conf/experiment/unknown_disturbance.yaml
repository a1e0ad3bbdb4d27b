# @package _global_
# The honest case: the same Eq. 28 disturbance and noise, but the control law is never told
# tau_d. With Table 3's gains the vehicle is lost within seconds, yaw first (model.md §6.5).
defaults:
  - override /disturbance: paper
  - override /noise: paper
  - override /sim: eval

compensation: none
