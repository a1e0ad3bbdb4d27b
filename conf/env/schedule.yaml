# The tuning environment that learns a gain schedule (the default of `auvctl train`): Eq. 26
# less the chattering the gains cause, a decision every 10 control steps (env/reward=tradeoff),
# and each episode's noise scaled by a factor drawn from [0.5, 2] (domain randomization; the
# randomized start is sim.eta0_spread / sim.nu0_spread of sim=train_randomized).
defaults:
  - paper
  - override reward: tradeoff
  - _self_

randomize:
  noise_scale: [0.5, 2.0]
