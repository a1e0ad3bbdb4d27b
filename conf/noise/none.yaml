# Noise-free measurement and process: the schema's neutral zeros.
defaults:
  - /schema/noise@_here_: noise
  - _self_
