# @package env
# Eq. 26 less what the gains cost the thrusters, decided every 10 control steps (0.1 s); Eq. 26's
# own numbers (chi, kappa, iota, k, the penalty) are those of env/reward/paper.yaml.
# The scale: near the operating point (|e| ~ 0.01 on a channel) Eq. 26 pays
# d/d|e| 1/(|e| + iota) = -1/(0.11)^2 ~ -83 per metre, i.e. ~0.8 per centimetre of error on one
# channel per policy step; chattering costs 1 per newton of |u_p[k] - u_p[k-1]| summed over
# the thrusters and the policy step's 10 control steps. Table 3's stiffest corner chatters
# ~27 N per policy step (5,469 N over 20 s), so holding it must buy back ~35 cm of error-channels
# per step: it does in the first fraction of a second, not once the errors are millimetres.
# The policy period is part of the trade: with period 1 exploration itself chatters.
defaults:
  - paper
  - _self_

policy_period: 10
reward:
  chattering: 1.0
