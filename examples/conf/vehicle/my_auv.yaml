# A vehicle of your own (docs/extending.md): the paper's AUV (vehicle/paper.yaml) carrying a
# 4 kg payload at its centre of gravity; `auvctl simulate vehicle=my_auv` from runs/conf/vehicle/.
# The defaults line types it with the vehicle schema: unknown keys and invalid values are refused.
defaults:
  - /schema/vehicle@_here_: vehicle
  - _self_

name: my_auv
mass: 14.0          # m [kg]: 10 + 4 of payload
gravity: 9.81
rho: 1040.0
volume: 0.0145      # B - W = 10.6 N: still positively buoyant
inertia: {ixx: 0.014, iyy: 0.216, izz: 0.095, ixy: 0.0045, iyz: 0.005, ixz: 0.0}   # x 1.4 [kg m^2]
r_g: [0.0, 0.0, 0.0]
r_b: [0.0, 0.0, 0.0]
added_mass: [11.68, 19.87, 43.6, 0.78, 1.53, 0.082]
linear_damping: [22.78, 26.8, 46.87, 1.56, 3.06, 0.82]
quadratic_damping: [22.89, 32.6, 55.6, 2.46, 3.06, 1.23]
size: [0.44, 0.3, 0.19]
thrusters:
  alpha_deg: 45.0
  l1: 0.10
  l2: 0.15
  l4: 0.10
  full_geometry: false
  max_thrust: null
