# @package _global_
# The paper's training setting (Sec. 4, model.md §8): 10 s episodes without disturbance, sensor
# noise, the start on the helix, Eq. 26 alone evaluated after every control step. Eq. 26 pays
# only for small errors, so the stiffest corner of Table 3's box wins and the policy learns a
# constant (policy=paper_eq26 is that policy). `auvctl train experiment=paper_training`.
defaults:
  - override /disturbance: none
  - override /sim: train
  - override /env: paper

trainer:
  warmup_steps: 1000   # the paper's scale: 1 of 200 episodes (the shipped paper_eq26 policy's setting)
