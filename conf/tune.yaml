# Root config of `auvctl tune`: Optuna searches a controller's gains on the evaluation scenario
# (the scenario of `auvctl eval`), one MLflow child run per trial.
#   auvctl tune controller=iismc n_trials=50 tune.objective=pose_rms
defaults:
  - /schema@_here_: tune
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller: iismc
  - sim: eval
  - eval: paper
  - mlflow: local
  - executor: local
  - experiment: null

seed: 0
compensation: feedforward
n_trials: 50              # trials this command adds to the study

tune:
  objective: mean_std_12  # mean_std_12 | pose_rms | effort | effort_net | chattering | peak_thrust | max_du | sum_du2 | saturation_s
  direction: minimize     # minimize | maximize
  study: null             # null: tune_<controller>_<objective>; the same name resumes the study
  storage: sqlite:///runs/optuna.db
  sampler_seed: 0
  search:                 # [low, high] per gain, shared by the six DOFs: Table 3's DIISMC ranges
    lam1: [1.0, 10.0]     # (a controller without a gain, SMC has no mu, beta, a, skips it)
    mu: [0.0, 5.0]
    xi: [0.01, 0.05]
    lam: [1.0, 10.0]
    beta: [0.01, 0.1]
    a: [0.01, 0.5]
  output_dir: runs/conf/controller   # the best gains, ready as controller=tuned_<study>
  workers: 1              # trial processes on the study at once, where `executor` runs them;
                          # > 1: storage journal:///... or a database URL
