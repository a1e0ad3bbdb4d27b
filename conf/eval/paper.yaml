# Evaluation over noise seeds (the paper reports one run; 10 seeds give mean and spread).
defaults:
  - /schema/eval@_here_: eval
  - _self_

seeds: 10   # a count (seeds 0 ... n-1) or a list, e.g. [0, 7, 42]
