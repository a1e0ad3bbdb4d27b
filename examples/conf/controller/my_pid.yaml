# A controller of your own (docs/extending.md): copy conf/ into runs/conf of your working folder,
# make my_pid.py importable (PYTHONPATH), then `auvctl simulate controller=my_pid`.
# Every key but _target_, name and model is a parameter of the target; auvctl passes model, dt
# and disturbance itself.
_target_: my_pid.PIDController
kp: [80.0, 80.0, 120.0, 30.0, 40.0, 10.0]    # [N/m, N m/rad] per DOF: x y z phi theta psi
kd: [60.0, 70.0, 110.0, 8.0, 12.0, 2.5]      # [N s/m, N m s/rad]
ki: [40.0, 40.0, 60.0, 15.0, 20.0, 5.0]      # [N/(m s), N m/(rad s)]
integral_limit: 0.5     # |int e| per DOF [m s, rad s]
feedforward: true       # M nu_d_dot + C nu_d + D nu_d + g(eta) of the reference motion
feed_disturbance: false # true: subtract the scenario's tau_d(t), as the sliding-mode laws' feedforward does
