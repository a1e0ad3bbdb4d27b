# DIISMC (model.md §7): the IISMC law of controller/iismc.yaml whose six parameters
# (lam1, mu, xi, lam, beta, a) a trained policy sets every policy period, from Eq. 25's
# observation of the measured state. The policy file carries its observation scales, action
# ranges (Table 3's DIISMC ranges) and policy period.
defaults:
  - /schema/controller@_here_: diismc
  - _self_

name: diismc
policy: ${policy}     # the root key: shipped | runs:/<run_id>/policy | a path to policy.npz
boundary_layer: 1.0   # Phi of Eq. 13
switching: sign
width: 0.1
compensation: ${compensation}   # the root key by default: feedforward (the paper) | none | observer
observer_time_constant: [0.5, 0.5, 0.5, 0.05, 0.05, 0.05]   # T [s] per DOF of the observer (compensation=observer), > 0
model: null
