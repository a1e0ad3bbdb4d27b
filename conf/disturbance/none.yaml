# No environmental disturbance (training default in the paper): the schema's neutral zeros.
defaults:
  - /schema/disturbance@_here_: disturbance
  - _self_

name: none
