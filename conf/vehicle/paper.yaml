# The AUV of Zhang et al. 2026, Table 2 (SI units; every hydrodynamic number a positive magnitude).
# Thruster tilt and arms are not given by the paper: model.md §2's assumptions.
defaults:
  - /schema/vehicle@_here_: vehicle
  - _self_

name: paper
mass: 10.0          # m [kg]
gravity: 9.81       # [m/s^2]
rho: 1040.0         # 1.04 g/cm^3 [kg/m^3]
volume: 0.0145      # displaced volume Delta [m^3]; B - W = 49.8 N (positively buoyant)
inertia: {ixx: 0.01, iyy: 0.154, izz: 0.068, ixy: 0.0032, iyz: 0.0036, ixz: 0.0}   # [kg m^2]
r_g: [0.0, 0.0, 0.0]  # centre of gravity [m]
r_b: [0.0, 0.0, 0.0]  # centre of buoyancy [m]
added_mass: [11.68, 19.87, 43.6, 0.78, 1.53, 0.082]          # X_u_dot ... N_r_dot
linear_damping: [22.78, 26.8, 46.87, 1.56, 3.06, 0.82]        # X_u ... N_r
quadratic_damping: [22.89, 32.6, 55.6, 2.46, 3.06, 1.23]      # X_uu ... N_rr
size: [0.44, 0.3, 0.19]  # L x W x H [m]
thrusters:
  alpha_deg: 45.0       # assumption
  l1: 0.10              # assumption [m]
  l2: 0.15              # assumption [m]
  l4: 0.10              # assumption [m]
  full_geometry: false  # true keeps the tilted thrusters' yaw moment that the paper's matrix drops
  max_thrust: null      # per-thruster saturation [N]; null = off, as in the paper
