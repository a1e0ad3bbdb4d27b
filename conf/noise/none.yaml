# Noise-free measurement and process.
defaults:
  - /schema/noise@_here_: noise
  - _self_

std: 0.0
process_std: 0.0
