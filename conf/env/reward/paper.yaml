# @package env
# Eq. 26 exactly (printed conditions corrected; the paper gives only the penalty, 1000: the rest are ours),
# evaluated after every control step as the paper does. It pays only for small errors, so the
# stiffest corner of Table 3's box wins: a policy trained on it learns a constant.
policy_period: 1          # control steps per policy step
reward:
  chi: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]   # 12 channels: e then e_nu
  kappa: 10.0
  iota: 0.1
  time_bonus: 1.0
  penalty: 1000.0
  chattering: 0.0
  effort_net: 0.0
  gain_rate: 0.0
