# Sliding mode control, constant-rate reaching law (Table 3). Gains: a number or 6 (per DOF).
defaults:
  - /schema/controller@_here_: smc
  - _self_

name: smc
lam1: 5.0
xi: 0.03
lam: 10.0
switching: sign       # sign | sat | tanh
width: 0.1            # w of sat(s/w), tanh(s/w)
compensation: ${compensation}   # the root key by default: feedforward (the paper) | none | observer
observer_time_constant: [0.5, 0.5, 0.5, 0.05, 0.05, 0.05]   # T [s] per DOF of the observer (compensation=observer), > 0
model: null           # the controller's own vehicle model; null = the plant's
