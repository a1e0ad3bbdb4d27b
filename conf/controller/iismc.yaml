# Improved integral SMC, Eqs. 8-15 (Table 3's representative gains). Gains: a number or 6 (per DOF).
defaults:
  - /schema/controller@_here_: iismc
  - _self_

name: iismc
lam1: 5.0
mu: 2.0
xi: 0.03
lam: 10.0
beta: 0.03
a: 0.2
boundary_layer: 1.0   # Phi of Eq. 13
switching: sign       # sign | sat | tanh
width: 0.1
compensation: ${compensation}   # the root key by default: feedforward (the paper) | none | observer
observer_time_constant: [0.5, 0.5, 0.5, 0.05, 0.05, 0.05]   # T [s] per DOF of the observer (compensation=observer), > 0
model: null           # the controller's own vehicle model; null = the plant's
