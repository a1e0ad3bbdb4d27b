# Evaluation episode (Sec. 4): one helix period.
defaults:
  - /schema/sim@_here_: sim
  - _self_

dt: 0.01
duration: 20.0
pitch_limit_deg: 85.0
position_limit: 5.0
eta0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
nu0: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
eta0_spread: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # per seed: eta0 + U(-spread, spread) (experiment=randomized_start)
nu0_spread: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
