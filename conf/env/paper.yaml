# The DIISMC tuning environment (model.md §8). Observation Eq. 25 (36 values) scaled by the fixed
# scales below; action: 6 values in [-1, 1] onto Table 3's ranges (lam1, mu, xi, lam, beta, a);
# the reward and the decision period from env/reward (paper: Eq. 26 every control step;
# tradeoff: Eq. 26 less the chattering the gains cause, every 10 steps).
defaults:
  - /schema/env@_here_: env
  - _self_
  - reward: paper

action_low:  [1.0, 0.0, 0.01, 1.0, 0.01, 0.01]
action_high: [10.0, 5.0, 0.05, 10.0, 0.1, 0.5]
error_limits: [1.0, 1.0, 1.0, 0.5, 0.5, 1.0]   # |e| of x, y, z [m], phi, theta, psi [rad]: terminated
obs_scale_e: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]          # e and e(t-h) divided by these
obs_scale_e_dot: [0.5, 0.5, 0.5, 0.5, 0.5, 0.5]      # e_dot and e_dot(t-h); the windowed integrals by scale * h
randomize:
  noise_scale: [1.0, 1.0]   # [low, high]: each episode's noise x U(low, high) (the start: sim.eta0_spread)
