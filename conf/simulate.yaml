# Root config of `auvctl simulate` and `auvctl.simulate()`: one closed-loop episode.
defaults:
  - /schema@_here_: simulate
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller: iismc
  - sim: eval
  - _self_

seed: 0  # noise seed
