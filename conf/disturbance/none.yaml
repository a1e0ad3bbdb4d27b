# No environmental disturbance (training default in the paper).
defaults:
  - /schema/disturbance@_here_: disturbance
  - _self_

name: none
bias:          [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
sin_amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
sin_frequency: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
cos_amplitude: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
cos_frequency: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
