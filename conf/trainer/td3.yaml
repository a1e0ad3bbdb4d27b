# TD3 (the paper's own suggestion, Sec. 5.1): twin critics, a delayed policy, target smoothing.
defaults:
  - ddpg
  - _self_

name: td3
twin_critics: true
policy_delay: 2
target_noise: 0.2
target_noise_clip: 0.5
