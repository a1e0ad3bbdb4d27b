# @package _global_
# What a practitioner would do: the Eq. 28 disturbance is unknown to the control law, which
# compensates a disturbance observer's estimate of it instead (controller.observer_time_constant).
defaults:
  - override /disturbance: paper
  - override /noise: paper
  - override /sim: eval

compensation: observer
