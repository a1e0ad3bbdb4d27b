# Eq. 28: tau_d,i = bias_i + sin_amplitude_i sin(sin_frequency_i t) + cos_amplitude_i cos(cos_frequency_i t)
# Order X, Y, Z [N], K, M, N [N m]; added to the thrust (negate to read the paper as tau_p - tau_d).
defaults:
  - /schema/disturbance@_here_: disturbance
  - _self_

name: paper
bias:          [0.4, 0.1, 0.1, 0.4, 0.4, 0.4]
sin_amplitude: [0.4, 0.3, 0.2, 0.2, 0.3, 0.4]
sin_frequency: [0.18, 0.12, 0.18, 0.06, 0.25, 0.18]
cos_amplitude: [0.2, 0.2, 0.3, 0.3, 0.2, 0.3]
cos_frequency: [0.25, 0.18, 0.06, 0.18, 0.12, 0.12]
