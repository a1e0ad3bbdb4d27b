# The DIISMC tuning environment (spec 9). Observation Eq. 25 (36 values) scaled by the fixed
# scales below; action: 6 values in [-1, 1] onto Table 3's ranges (lam1, mu, xi, lam, beta, a);
# reward Eq. 26 (printed conditions corrected). The paper gives no reward numbers: ours.
defaults:
  - /schema/env@_here_: env
  - _self_

policy_period: 1          # control steps per policy step (the paper: every step)
action_low:  [1.0, 0.0, 0.01, 1.0, 0.01, 0.01]
action_high: [10.0, 5.0, 0.05, 10.0, 0.1, 0.5]
error_limits: [1.0, 1.0, 1.0, 0.5, 0.5, 1.0]   # |e| of x, y, z [m], phi, theta, psi [rad]: terminated
obs_scale_e: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]          # e and e(t-h) divided by these
obs_scale_e_dot: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]      # e_dot and e_dot(t-h); the windowed integrals by scale * h
reward:
  chi: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]   # 12 channels: e then e_nu
  kappa: 10.0
  iota: 0.1
  time_bonus: 1.0
  penalty: 1000.0
