# Gaussian noise (model.md §4; the paper gives no size). Seeded by the root `seed`.
defaults:
  - /schema/noise@_here_: noise
  - _self_

std: 0.001        # sensor noise on the measured [eta, nu]: one number or 12
process_std: 0.0  # process noise added to tau_d, held per step: one number or 6 [N, N m]
