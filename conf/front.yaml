# Root config of `auvctl front`: the front of a family of open-loop gains (front.family: constant
# gains shared by the DOFs, per DOF, or K phases with switch times). Optuna (NSGA-II by default,
# or CMA-ES under caps) searches the gains of `controller` (iismc or smc) for two objectives, both minimized, on the
# evaluation scenario (the scenario of `auvctl eval`), a generation of trials x eval.seeds in one
# batched engine call; the reference controllers below, on the same scenario and seeds, are placed
# on the front. One MLflow run: tables/front, tables/references, figures/pareto_front.png.
#   auvctl front                                   # 200 trials, pose_rms vs chattering
#   auvctl front front.objectives=[mean_std_12,effort_net] n_trials=400
#   auvctl front --save 137                        # trial 137 as controller=front_<study>_137 (adds no trials)
#   auvctl front front.family=phases front.sampler=cmaes n_trials=600   # 2-phase schedules, CMA-ES at the references' chattering
defaults:
  - /schema@_here_: front
  - _self_
  - vehicle: paper
  - trajectory: helix
  - disturbance: paper
  - noise: paper
  - controller: iismc                   # the law whose constant gains are searched: iismc | smc
  - controller@references.smc: smc      # placed on the front: Table 3's SMC and IISMC gains,
  - controller@references.iismc: iismc  # DIISMC with the shipped policy (and with policy=, if
  - controller@references.diismc: diismc  # another one is given); +controller@references.<name>=...
  - sim: eval
  - eval: paper
  - mlflow: local
  - executor: local
  - experiment: null

seed: 0
compensation: feedforward
policy: shipped           # DIISMC's policy on the front; another one (runs:/<run_id>/policy, a path) is placed beside the shipped one
n_trials: null            # trials this command adds to the study; null: 200, or 0 when front.save is given

front:
  objectives: [pose_rms, chattering]   # two of pose_rms | mean_std_12 | chattering | effort_net | peak_thrust | max_du | sum_du2, both minimized
  family: scalar          # what a trial is: scalar (one gain set, each gain shared by the DOFs) | per_dof (each gain
                          # 6 numbers) | phases (front.phases gain sets, scalar, with switch times) | phases_per_dof
  phases: 2               # K, the gain sets of a phases family (2 to 4): phase i from its start time p<i>.at on
  switch_times: [0.02, 10.0]   # [low, high] s of a phase's start time, log-uniform (capped at sim.duration)
  sampler: nsga2          # nsga2 | tpe (multi-objective TPE) | cmaes (CMA-ES on objective 1 under each of front.caps)
  caps: null              # cmaes: caps on objective 2, n_trials split among them; null: the references' values
  population: 25          # trials per NSGA-II generation (tpe: per batch), evaluated in one engine call
  study: null             # null: front_<controller>_<objective 1>_<objective 2>; the same name resumes the study
  storage: sqlite:///runs/optuna.db   # beside auvctl tune's studies; journal:///runs/front.log: Optuna's journal file (faster writes)
  sampler_seed: 0
  search:                 # [low, high] per gain, shared by the six DOFs: wider than Table 3's DIISMC ranges
    lam1: [0.5, 20.0]     # (Table 3: [1, 10]; a controller without a gain, SMC has no mu, beta, a, skips it)
    mu: [0.0, 10.0]       # ([0, 5])
    xi: [0.001, 0.2]      # ([0.01, 0.05])
    lam: [0.5, 20.0]      # ([1, 10])
    beta: [0.001, 0.3]    # ([0.01, 0.1])
    a: [0.01, 0.99]       # ([0.01, 0.5])
  log: [lam1, xi, lam, beta]   # gains sampled log-uniformly (low > 0); the others uniformly
  save: []                # completed trials to write as controller=front_<study>_<trial> (--save N)
  output_dir: runs/conf/controller
