# DDPG with Table 1's hyper-parameters (model.md §8); the paper trains 200 episodes of 10 s.
defaults:
  - /schema/trainer@_here_: trainer
  - _self_

name: ddpg
actor_hidden: [128, 64]     # 36 -> 128 -> 64 -> 6, ReLU, tanh out
critic_hidden: [128, 64]    # state -> 128, the action joins at the second layer -> 64 -> 1
lr_actor: 1.0e-3
lr_critic: 1.0e-3
gamma: 0.99
tau: 0.005
batch_size: 128
buffer_size: 1000000
twin_critics: false
policy_delay: 1
target_noise: 0.0
target_noise_clip: 0.5
episodes: 200
warmup_steps: 5000          # env steps of uniform random actions first (env=schedule: 50 episodes)
noise_start: 0.2            # Gaussian exploration, decaying linearly to noise_end
noise_end: 0.1
updates_per_step: 1
threads: 1                  # torch threads
checkpoint_every: 10        # episodes
eval_every: 10              # episodes: the current actor as DIISMC on the evaluation scenario
eval_seeds: 10              # noise seeds of that evaluation (those of auvctl eval)
eval_experiment: paper_table4
