# Training episode (Sec. 4): 10 s.
defaults:
  - eval
  - _self_

duration: 10.0
