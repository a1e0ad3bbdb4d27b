# Root config of `auvctl robustness`: the controllers below crossed with what they know of
# tau_d, sensor noise, model mismatch and thruster saturation; every cell over eval.seeds
# seeds on the batched path, one MLflow run with the report table and figures.
#   auvctl robustness eval.seeds=20 robustness.mismatch=[-0.2,-0.1,0,0.1,0.2]
defaults:
  - /schema@_here_: robustness
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller@controllers.smc: smc
  - controller@controllers.iismc: iismc
  - controller@controllers.diismc: diismc
  - sim: eval
  - eval: paper
  - mlflow: local
  - executor: local
  - experiment: null

seed: 0
compensation: feedforward   # the controllers' default; each cell sets its own
baseline: smc

robustness:
  compensation: [feedforward, none, observer]   # what the law knows of tau_d: the true value, nothing, an estimate
  noise_scale: [1.0, 10.0]    # x noise.std (sensors) and noise.process_std
  mismatch: [-0.2, 0.0, 0.2]  # the plant's mass, inertia, added mass and damping x (1 + m); controllers keep the nominal model
  saturation: [false, true]   # the plant's thrusters unlimited, or limited to max_thrust (whatever vehicle.thrusters says)
  max_thrust: 35.0            # [N]: above what SMC needs here (27.5 N), below the peaks of IISMC (36.7 N); hover needs 17.6 N (24.5 N at mismatch -0.2)
  metric: mean_std_12         # the report's headline: mean_std_12 | pose_rms | effort | effort_net | chattering | peak_thrust | max_du | sum_du2 | saturation_s
