"""The commands' configuration: each command's root config (a scenario of
:mod:`auvctl.config.library` plus what the application runs it with: the tracking store,
figures, Monte-Carlo settings and executors, tuning, fronts, robustness), the ceilings of this
machine's processes, and their registration in Hydra's ConfigStore. Only the application
(``auvctl.app``, ``auvctl.compose``) imports this.
"""

from __future__ import annotations

import enum
import functools
import math
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from omegaconf import MISSING

from auvctl.config.library import (
    CONTROLLER_SCHEMAS,
    DEFAULT_TRANSIENT_S,
    LABEL,
    LABEL_RULE,
    TARGET_KEY,
    DisturbanceConfig,
    EnvConfig,
    HelixConfig,
    IISMCConfig,
    NoiseConfig,
    SimConfig,
    TrainerConfig,
    VehicleConfig,
    controller_name,
    controller_rules,
    is_user_controller,
    phase_timing_rules,
)
from auvctl.config.rules import (
    MAX_SEED,
    Violation,
    check_positive,
)
from auvctl.options import GAIN_NAMES, OBJECTIVES, Compensation
from auvctl.statistics import FRONT
from auvctl.statistics import names as statistic_names

MAX_EVAL_SEEDS = 1_000_000
PROCESSES_PER_CORE = 4  # the most processes a count may ask per core: more only share the same cores
PROCESS_MEMORY_GB = 0.4  # what one worker process holds (a chunk worker measured 335 MB resident)


def local_process_ceiling() -> tuple[int, str]:
    """The most worker processes this machine is asked for at once, and why: 4 per core it may
    use, and no more than its available memory holds at PROCESS_MEMORY_GB each."""
    import os

    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # (not Linux)
        cores = os.cpu_count() or 1
    ceiling, why = PROCESSES_PER_CORE * cores, f"{PROCESSES_PER_CORE} per core, {cores} core(s) here"
    try:
        with open("/proc/meminfo") as meminfo:
            available_kb = next(int(line.split()[1]) for line in meminfo if line.startswith("MemAvailable:"))
    except (OSError, StopIteration, ValueError, IndexError):
        return ceiling, why
    by_memory = max(1, int(available_kb / 2**20 / PROCESS_MEMORY_GB))
    if by_memory < ceiling:
        return by_memory, f"{available_kb / 2**20:.1f} GB available at {PROCESS_MEMORY_GB:g} GB each"
    return ceiling, why


def check_local_processes(count: int) -> str | None:
    """The rule a count of this machine's processes breaks, or None."""
    ceiling, why = local_process_ceiling()
    return None if count <= ceiling else f"must be at most {ceiling} on this machine ({why})"


MAX_EXPERIMENT_NAME = 256


@dataclass
class MLflowConfig:
    """Where runs are tracked. Relative paths are relative to the working directory."""

    tracking_uri: str | None = None  # null: $MLFLOW_TRACKING_URI, else sqlite:///runs/mlflow.db
    artifact_root: str = "runs/artifacts"  # artifact location of experiments this store creates
    experiment: str = "auvctl"
    log_figures: bool = True
    log_timeseries: bool = True
    timeout_s: float = 60.0  # the longest one call to the store may take (a server that never answers)

    def check(self) -> Iterator[Violation]:
        from auvctl.options import TRACKING_SCHEMES, redact, scheme_of

        if not self.experiment.strip():
            yield "experiment", self.experiment, "must be a non-empty name"
        elif len(self.experiment) > MAX_EXPERIMENT_NAME:  # (MLflow's experiments.name column)
            yield ("experiment", f"{self.experiment[:40]}... ({len(self.experiment):,} characters)",
                   f"must be at most {MAX_EXPERIMENT_NAME} characters")
        if self.tracking_uri is not None and scheme_of(self.tracking_uri) not in ("", *TRACKING_SCHEMES):
            yield "tracking_uri", redact(self.tracking_uri), f"the scheme must be one of {', '.join(TRACKING_SCHEMES)}"
        if not (isinstance(self.timeout_s, (int, float)) and 0 < self.timeout_s < 1e6):
            yield "timeout_s", self.timeout_s, "must be a number of seconds > 0"


@dataclass
class EvalSettings:
    """The evaluation over noise seeds (Eq. 28 disturbance plus noise, 20 s by default)."""

    seeds: Any = 10  # a count n (seeds 0 ... n-1) or an explicit list of seeds
    # pose RMS and chattering are also reported over t < transient_s and over the rest
    # (*_transient, *_steady); null: DEFAULT_TRANSIENT_S, and an episode that short is all transient
    transient_s: float | None = None
    # eval: the seeds split into this many chunks, each evaluated where `executor` runs it (the
    # same statistics, seed for seed, as one batched call); 1: all in this process
    chunks: int = 1

    def seed_list(self) -> list[int]:
        return list(range(int(self.seeds))) if np.isscalar(self.seeds) else [int(x) for x in self.seeds]

    def check(self) -> Iterator[Violation]:
        if np.isscalar(self.seeds):
            if isinstance(self.seeds, bool) or not (isinstance(self.seeds, int) and self.seeds >= 1):
                yield "seeds", self.seeds, "must be a count >= 1 or a list of seeds >= 0"
            elif self.seeds > MAX_EVAL_SEEDS:
                yield "seeds", self.seeds, (f"must be at most {MAX_EVAL_SEEDS:,} (each is an episode: "
                                            f"{self.seeds:,} would take days)")
        elif not self.seeds or not all(isinstance(x, int) and not isinstance(x, bool) and 0 <= x <= MAX_SEED
                                       for x in self.seeds):
            yield "seeds", self.seeds, f"must be a count >= 1 or a non-empty list of seeds in [0, {MAX_SEED}]"
        elif len(self.seeds) > MAX_EVAL_SEEDS:
            yield "seeds", f"[{len(self.seeds)} seeds]", f"must list at most {MAX_EVAL_SEEDS:,} seeds"
        elif len(set(self.seeds)) < len(self.seeds):  # a seed twice counts one episode twice in every mean
            yield "seeds", list(self.seeds)[:20], "must list each seed once"
        if self.transient_s is not None and not (math.isfinite(self.transient_s) and self.transient_s >= 0):
            yield "transient_s", self.transient_s, f"must be >= 0 s (or null: {DEFAULT_TRANSIENT_S:g} s)"
        if isinstance(self.chunks, bool) or not isinstance(self.chunks, int) or self.chunks < 1:
            yield "chunks", self.chunks, "must be a count >= 1"


EXECUTORS = ("local", "ray", "slurm", "local_submitit")  # conf/executor/: auvctl.app.executors


@dataclass
class ExecutorSettings:
    """Where a command's parallel work runs (the ``executor`` group): a multirun's jobs, and in a
    job its evaluation's chunks (``eval.chunks``), its front's generations (split ``eval.chunks``
    ways) and tune's workers (``tune.workers``). A multirun's job that runs elsewhere (Ray, SLURM,
    submitit's local jobs) runs its own chunks and workers in processes of where it runs."""

    name: str = "local"  # local | ray | slurm | local_submitit
    jobs: int = 1  # local: a multirun's jobs at once, each in a worker process (1: one after another, here)
    # slurm, local_submitit: submitit's job parameters (timeout_min, cpus_per_task, mem_gb,
    # slurm_partition, slurm_account, slurm_setup, ...: the names of submitit's AutoExecutor)
    submitit: dict[str, Any] = field(default_factory=dict)
    # ray: ray.init's keywords; address null: the cluster RAY_ADDRESS names, else a Ray of this machine
    ray: dict[str, Any] = field(default_factory=dict)

    def check(self) -> Iterator[Violation]:
        if self.name not in EXECUTORS:
            yield "name", self.name, f"must be one of {', '.join(EXECUTORS)}"
        if isinstance(self.jobs, bool) or not isinstance(self.jobs, int) or self.jobs < 1:
            yield "jobs", self.jobs, "must be a count >= 1"
        elif self.jobs > 1 and self.name != "local":
            yield "jobs", self.jobs, f"is executor=local's (executor={self.name} runs a multirun's jobs at once)"
        elif rule := check_local_processes(self.jobs):
            yield "jobs", self.jobs, f"{rule}: each job runs in a process of it"


def _check_transient(cfg: Any) -> Iterator[Violation]:
    """eval.transient_s, when given, must fit in the episode (a rule across the eval and sim groups)."""
    value, duration = cfg.eval.transient_s, cfg.sim.duration
    if (value is not None and math.isfinite(value) and value >= 0 and math.isfinite(duration)
            and value > duration + 1e-9):
        yield "eval.transient_s", value, f"must not exceed the episode, sim.duration={duration:g} s"


FIGURE_FORMATS = ("png", "pdf", "svg")  # (auvctl.figures.plots.FIGURE_FORMATS)
MAX_FIGURE_DPI = 600  # a 15 x 12 inch figure at 600 dpi is 9,000 x 7,200 pixels, 260 MB to draw


@dataclass
class FigureSettings:
    """How every command writes its figures: always a PNG (what MLflow's UI and the report show)
    at ``dpi``, and a copy in each other format listed (pdf, svg: vector, for a paper)."""

    format: list[str] = field(default_factory=lambda: ["png"])
    dpi: int = 100

    def check(self) -> Iterator[Violation]:
        if not self.format or any(f not in FIGURE_FORMATS for f in self.format) or len(set(self.format)) < len(
                self.format):
            yield "format", list(self.format), f"must list one or more of {', '.join(FIGURE_FORMATS)}, each once"
        if isinstance(self.dpi, bool) or not isinstance(self.dpi, int) or not 20 <= self.dpi <= MAX_FIGURE_DPI:
            yield "dpi", self.dpi, f"must be a whole number of dots per inch in [20, {MAX_FIGURE_DPI}]"


@dataclass
class ScenarioConfig:
    """What every run command shares: the plant, the task, the noise, timing and tracking."""

    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    trajectory: HelixConfig = field(default_factory=HelixConfig)
    disturbance: DisturbanceConfig = field(default_factory=DisturbanceConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    compensation: Compensation = Compensation.feedforward  # what controllers are told of tau_d (their default)
    policy: str = "shipped"  # the DIISMC policy controller configs take by default (controller/diismc.yaml)
    seed: int = 0
    mlflow: MLflowConfig = field(default_factory=MLflowConfig)
    figures: FigureSettings = field(default_factory=FigureSettings)
    executor: ExecutorSettings = field(default_factory=ExecutorSettings)

    def check(self) -> Iterator[Violation]:
        if not 0 <= self.seed <= MAX_SEED:
            yield "seed", self.seed, f"must be in [0, {MAX_SEED}]"


@dataclass
class SimulateConfig(ScenarioConfig):
    """Root config of one closed-loop episode (`auvctl simulate`, `auvctl.simulate()`)."""

    controller: Any = MISSING  # one of CONTROLLER_SCHEMAS, chosen by the controller group
    # simulate reads eval.transient_s only (its one seed is ``seed``): the statistics' window
    # is the evaluation's setting, not the scenario's timing (sim.*), and the same key everywhere
    eval: EvalSettings = field(default_factory=EvalSettings)

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        yield from _check_transient(self)
        yield from controller_rules("controller", self.controller)
        yield from phase_timing_rules("controller", self.controller, self.sim.duration)


@dataclass
class EvalConfig(SimulateConfig):
    """Root config of `auvctl eval`: one controller over ``eval.seeds`` noise seeds."""

    resume: str | None = None  # a chunked eval's run id: go on with the chunks it kept (auvctl eval --resume)

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        if self.resume is not None and type(self) is not EvalConfig:
            yield "resume", self.resume, "is eval's (a chunked eval's run); tune and front resume by their study"
        if self.eval.chunks > 1 and is_user_controller(self.controller):
            yield ("eval.chunks", self.eval.chunks, "> 1 needs a compiled law (smc, iismc, diismc): a controller of "
                   "your own runs one Python episode per seed")
        if self.eval.chunks > 1 and self.executor.name in ("local", "local_submitit") and (
                rule := check_local_processes(self.eval.chunks)):
            yield "eval.chunks", self.eval.chunks, f"{rule}: each chunk is a process of it"
        if self.eval.chunks > 1 and self.executor.name == "ray":
            import importlib.util

            if importlib.util.find_spec("ray") is None:
                yield "executor.name", "ray", "needs Ray installed: pip install \"auvctl[ray]\""


@dataclass
class CompareConfig(ScenarioConfig):
    """Root config of `auvctl compare`: several controllers under identical conditions."""

    controllers: dict[str, Any] = field(default_factory=dict)  # name -> controller config
    baseline: str = "smc"  # the controller improvements are measured against
    eval: EvalSettings = field(default_factory=EvalSettings)

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        yield from _check_transient(self)
        for name, node in self.controllers.items():
            if not LABEL.fullmatch(str(name)):
                yield "controllers", f"{str(name)[:60]}...", f"a controller's key {LABEL_RULE}"
            yield from controller_rules(f"controllers.{name}", node)
            yield from phase_timing_rules(f"controllers.{name}", node, self.sim.duration)
        if not self.controllers:
            yield "controllers", self.controllers, "must name at least one controller"
        elif self.baseline not in self.controllers:
            yield "baseline", self.baseline, f"must be one of the compared controllers {sorted(self.controllers)}"


@dataclass
class TrainConfig(ScenarioConfig):
    """Root config of training the DDPG gain tuner (`auvctl train`, `auvctl.rl.TrackingEnv`)."""

    controller: Any = MISSING  # the IISMC law whose gains the agent sets
    env: EnvConfig = field(default_factory=EnvConfig)
    trainer: TrainerConfig = field(default_factory=TrainerConfig)
    resume: str | None = None  # a training run's id: continue it from its last checkpoint

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        name = getattr(self.controller, "name", None)
        if is_user_controller(self.controller):
            yield ("controller", controller_name(self.controller),
                   "train sets the gains of the iismc law: a controller of your own (_target_) has none")
        elif name == "diismc":
            yield "controller", name, "diismc's gains come from a policy already: train the iismc law's"
        elif not isinstance(self.controller, IISMCConfig):  # (smc: an AttributeError once training began)
            yield ("controller", name,
                   "train sets the gains of the iismc law (controller=iismc): smc has no integral terms")


class Direction(enum.Enum):
    minimize = "minimize"
    maximize = "maximize"


@dataclass
class TuneSettings:
    """Optuna's search of a controller's gains (`auvctl tune`); one trial = one evaluation over
    ``eval.seeds``, each searched gain shared by the six DOFs (as the DIISMC policy sets them)."""

    objective: str = "mean_std_12"  # a statistic of the evaluation (OBJECTIVES)
    direction: Direction = Direction.minimize
    study: str | None = None  # the Optuna study's name; null: tune_<controller>_<objective>
    storage: str = "sqlite:///runs/optuna.db"  # where the study lives: the same command resumes it
    sampler_seed: int = 0  # TPE's seed: the same study, seed and trials give the same search
    search: dict[str, list[float]] = MISSING  # tune.yaml: Table 3's DIISMC ranges
    output_dir: str = "runs/conf/controller"  # the best gains as controller=tuned_<study> (see README)
    # processes running trials at once on the study (needs a storage safe for them), where
    # `executor` runs them: local (forked here), ray (tasks), slurm or local_submitit (jobs)
    workers: int = 1

    def check(self) -> Iterator[Violation]:
        if self.workers < 1:
            yield "workers", self.workers, "must be >= 1"
        elif self.workers > 1 and self.storage.startswith("sqlite:"):
            yield ("workers", self.workers, "> 1 needs a storage safe for concurrent writers, not sqlite: "
                   "tune.storage=journal:///runs/optuna.journal (one machine) or a database server URL")
        if self.objective not in OBJECTIVES:
            yield "objective", self.objective, f"must be one of {', '.join(OBJECTIVES)}"
        yield from _search_rules(self.sampler_seed, self.search, "tunable", in_domain=False)
        if self.study is not None and not re.fullmatch(r"[A-Za-z0-9_-]{1,100}", self.study):
            yield "study", self.study, "must be 1-100 letters, digits, '_' or '-' (it names the tuned controller file)"


@dataclass
class TuneConfig(EvalConfig):
    """Root config of `auvctl tune`: the evaluation scenario, a controller, Optuna's search."""

    n_trials: int = 50  # trials added to the study by this command
    tune: TuneSettings = field(default_factory=TuneSettings)

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        if self.n_trials < 1:
            yield "n_trials", self.n_trials, "must be >= 1"
        elif self.n_trials > MAX_TRIALS:
            yield "n_trials", self.n_trials, f"must be at most {MAX_TRIALS:,} (one command's trials)"
        name = getattr(self.controller, "name", None)
        if is_user_controller(self.controller):
            yield ("controller", controller_name(self.controller),
                   "tune searches the gains of smc or iismc: a controller of your own (_target_) has none")
        elif name == "diismc":
            yield "controller", name, "diismc's gains come from its policy: tune smc or iismc"
        elif not any(hasattr(self.controller, k) for k in self.tune.search):
            yield "tune.search", list(self.tune.search), f"names none of {name}'s gains"
        if self.tune.workers > 1 and self.executor.name == "local" and (
                rule := check_local_processes(self.tune.workers)):
            yield "tune.workers", self.tune.workers, f"{rule}: each worker is a process of it"
        if self.tune.workers > 1 and self.executor.name == "ray":
            import importlib.util

            if importlib.util.find_spec("ray") is None:
                yield "executor.name", "ray", "needs Ray installed: pip install \"auvctl[ray]\""



# The statistics a constant-gain front (`auvctl front`) trades off: two of them, both minimized.
FRONT_OBJECTIVES = statistic_names(FRONT)
GAIN_DOMAINS = {"lam1": "> 0", "mu": ">= 0", "xi": "> 0", "lam": "> 0", "beta": "> 0", "a": "in (0, 1)"}
def _search_rules(sampler_seed: int, search: Mapping[str, Any], kind: str, in_domain: bool) -> Iterator[Violation]:
    """tune.search's and front.search's rules: a box of [low, high] per gain (inside the gain's
    domain, ``in_domain``), and the sampler's seed."""
    if sampler_seed < 0:
        yield "sampler_seed", sampler_seed, "must be >= 0"
    if not search:
        yield "search", search, "must name at least one gain"
    for name, bounds in search.items():
        if name not in GAIN_NAMES:
            yield f"search.{name}", bounds, f"not a {kind} gain ({', '.join(GAIN_NAMES)})"
        elif (len(bounds) != 2 or not all(isinstance(b, (int, float)) and math.isfinite(b) for b in bounds)
              or not bounds[0] < bounds[1]):
            yield f"search.{name}", bounds, "must be [low, high] with low < high"
        elif in_domain and not _in_domain(name, *bounds):
            yield f"search.{name}", bounds, f"must lie where {name} is valid ({name} {GAIN_DOMAINS[name]})"


# (a trial is an evaluation, 0.05 s at the least here: a million is half a day of one command)
MAX_TRIALS = 1_000_000
DEFAULT_FRONT_TRIALS = 200  # n_trials of `auvctl front` when null and nothing is saved


class FrontSampler(enum.Enum):
    nsga2 = "nsga2"  # NSGA-II: a generation of front.population trials is one batched evaluation
    tpe = "tpe"  # multi-objective TPE, front.population trials asked (constant liar) per batch
    cmaes = "cmaes"  # CMA-ES on the first objective under a cap on the second, at each of front.caps


class FrontFamily(enum.Enum):
    """What a front's trial is (model.md §6.8): the gain schedules a family holds."""

    scalar = "scalar"  # one constant gain set, each gain shared by the six DOFs
    per_dof = "per_dof"  # one constant gain set, each gain per DOF (6 numbers)
    phases = "phases"  # front.phases gain sets (scalar gains) with their switch times
    phases_per_dof = "phases_per_dof"  # front.phases gain sets of per-DOF gains with their switch times


MAX_FRONT_PHASES = 4


def _in_domain(name: str, low: float, high: float) -> bool:
    if name == "mu":
        return low >= 0
    return low > 0 and (name != "a" or high < 1)


@dataclass
class FrontSettings:
    """Optuna's multi-objective search of a law's constant gains (`auvctl front`): each trial one
    gain set shared by the six DOFs, evaluated over ``eval.seeds``; both objectives minimized."""

    objectives: list[str] = field(default_factory=lambda: ["pose_rms", "chattering"])
    sampler: FrontSampler = FrontSampler.nsga2
    population: int = 25  # trials per generation (nsga2) or batch (tpe): one batched engine call
    study: str | None = None  # null: front_<controller>_<objective 1>_<objective 2>; the same name resumes it
    storage: str = "sqlite:///runs/optuna.db"
    sampler_seed: int = 0
    search: dict[str, list[float]] = MISSING  # front.yaml: wider than Table 3's ranges in every gain
    log: list[str] = field(default_factory=lambda: ["lam1", "xi", "lam", "beta"])  # sampled log-uniformly
    save: list[int] = field(default_factory=list)  # completed trials to write as controller=front_<study>_<n>
    output_dir: str = "runs/conf/controller"
    family: FrontFamily = FrontFamily.scalar  # what a trial is: scalar | per_dof | phases | phases_per_dof
    phases: int = 2  # K, the gain sets of a phases family
    switch_times: list[float] = field(default_factory=lambda: [0.02, 10.0])  # [low, high] s, log-uniform
    caps: list[float] | None = None  # sampler=cmaes: caps on the second objective; null: the references' values

    def check(self) -> Iterator[Violation]:
        if self.family in (FrontFamily.phases, FrontFamily.phases_per_dof) and not (
                isinstance(self.phases, int) and 2 <= self.phases <= MAX_FRONT_PHASES):
            yield ("phases", self.phases,
                   f"must be the number of gain sets K of a phases family, 2 to {MAX_FRONT_PHASES}")
        times = list(self.switch_times)
        if len(times) != 2 or not all(isinstance(t, (int, float)) and math.isfinite(t) for t in times) or not (
                0 < times[0] < times[1]):
            yield "switch_times", times, "must be [low, high] s with 0 < low < high (sampled log-uniformly)"
        if self.caps is not None and (not self.caps or not all(
                isinstance(c, (int, float)) and math.isfinite(c) and c > 0 for c in self.caps)):
            yield "caps", list(self.caps), "must be values > 0 of the second objective (or null: the references')"
        objectives = list(self.objectives)
        unknown = [o for o in objectives if o not in FRONT_OBJECTIVES]
        if len(objectives) != 2 or unknown or objectives[0] == objectives[1]:
            what = f" ({', '.join(map(repr, unknown))} is not one)" if unknown else ""
            yield "objectives", objectives, f"must be two different statistics of {', '.join(FRONT_OBJECTIVES)}{what}"
        if not (isinstance(self.population, int) and self.population >= 2):
            yield "population", self.population, "must be >= 2 trials"
        yield from _search_rules(self.sampler_seed, self.search, "searchable", in_domain=True)
        for name in self.log:
            if name not in self.search:
                yield "log", list(self.log), f"{name!r} is not a gain of front.search"
            elif self.search[name][0] <= 0:
                yield "log", list(self.log), f"{name!r} is sampled log-uniformly: its low bound must be > 0"
        if not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in self.save):
            yield "save", list(self.save), "must be trial numbers >= 0"
        elif len(set(self.save)) != len(self.save):
            yield "save", list(self.save), "must not name a trial twice"
        if self.study is not None and not re.fullmatch(r"[A-Za-z0-9_-]{1,100}", self.study):
            yield "study", self.study, "must be 1-100 letters, digits, '_' or '-' (it names saved controller files)"


@dataclass
class FrontConfig(EvalConfig):
    """Root config of `auvctl front`: the evaluation scenario, the law whose constant gains are
    searched (``controller``), the reference controllers placed on the front, Optuna's search."""

    n_trials: int | None = None  # trials added to the study; null: DEFAULT_FRONT_TRIALS, or 0 with front.save
    references: dict[str, Any] = field(default_factory=dict)  # name -> controller config, placed on the front
    front: FrontSettings = field(default_factory=FrontSettings)

    def trials_to_add(self) -> int:
        if self.n_trials is not None:
            return self.n_trials
        return 0 if self.front.save else DEFAULT_FRONT_TRIALS

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        if self.n_trials is not None and self.n_trials < 0:
            yield "n_trials", self.n_trials, "must be >= 0 (0: no new trials, the front as it is)"
        elif self.n_trials is not None and self.n_trials > MAX_TRIALS:
            yield "n_trials", self.n_trials, f"must be at most {MAX_TRIALS:,} (one command's trials)"
        name = getattr(self.controller, "name", None)
        if is_user_controller(self.controller):
            yield ("controller", controller_name(self.controller),
                   "front searches the constant gains of smc or iismc: a controller of your own (_target_) has none")
        elif name == "diismc":
            yield "controller", name, "diismc's gains come from its policy: search smc or iismc (policy= places it)"
        elif not any(hasattr(self.controller, k) for k in self.front.search):
            yield "front.search", list(self.front.search), f"names none of {name}'s gains"
        elif getattr(self.controller, "phases", None) and self.front.family in (FrontFamily.phases,
                                                                                 FrontFamily.phases_per_dof):
            yield ("controller.phases", list(self.controller.phases),
                   "must be empty: front.family=phases searches the phases itself")
        if self.front.family in (FrontFamily.phases, FrontFamily.phases_per_dof) and (
                self.front.switch_times[0] >= self.sim.duration):
            yield ("front.switch_times", list(self.front.switch_times),
                   f"must start before the run's end (sim.duration={self.sim.duration} s)")
        for ref_name, node in self.references.items():
            yield from phase_timing_rules(f"references.{ref_name}", node, self.sim.duration)


@dataclass
class RobustnessSettings:
    """The grid of `auvctl robustness`: every controller crossed with each value below, each
    cell evaluated over ``eval.seeds`` seeds on the batched path."""

    compensation: list[Compensation] = field(default_factory=lambda: [Compensation.feedforward, Compensation.none,
                                                                      Compensation.observer])
    noise_scale: list[float] = field(default_factory=lambda: [1.0, 10.0])  # x noise.std and noise.process_std
    # the plant's mass, inertia, added mass and damping x (1 + m); the controllers keep the nominal model
    mismatch: list[float] = field(default_factory=lambda: [-0.2, 0.0, 0.2])
    saturation: list[bool] = field(default_factory=lambda: [False, True])  # unlimited, or limited to max_thrust
    max_thrust: float = 35.0  # per-thruster limit [N] where saturation is on (hover needs 17.6 N nominally)
    metric: str = "mean_std_12"  # the headline statistic of the report (OBJECTIVES)

    def check(self) -> Iterator[Violation]:
        for name in ("compensation", "noise_scale", "mismatch", "saturation"):
            values = getattr(self, name)
            if not values:
                yield name, values, "must list at least one value"
            elif len(set(values)) != len(values):
                yield name, values, "must not list a value twice"
        if not all(math.isfinite(v) and v >= 0 for v in self.noise_scale):
            yield "noise_scale", self.noise_scale, "entries must be >= 0"
        if not all(-1 < v < 1 for v in self.mismatch):
            yield "mismatch", self.mismatch, "entries must be in (-1, 1): scaled values stay positive"
        yield from check_positive(self, "max_thrust")
        if self.metric not in OBJECTIVES:
            yield "metric", self.metric, f"must be one of {', '.join(OBJECTIVES)}"


@dataclass
class RobustnessConfig(CompareConfig):
    """Root config of `auvctl robustness`: controllers x what they know of tau_d x sensor noise x
    model mismatch x thruster saturation."""

    robustness: RobustnessSettings = field(default_factory=RobustnessSettings)

    def check(self) -> Iterator[Violation]:
        yield from super().check()
        for name, node in self.controllers.items():
            if is_user_controller(node):
                yield (f"controllers.{name}", node[TARGET_KEY],
                       "robustness varies what the sliding-mode laws are told of tau_d, on the compiled path: "
                       "compare a controller of your own instead (auvctl compare)")


@functools.cache  # once a process: storing them costs ~0.5 s, paid per job by a sweep's checks before
def register_configs() -> None:
    """Put the schemas in Hydra's ConfigStore under ``schema/``, where no group lists them as options."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(group="schema", name="simulate", node=SimulateConfig)
    cs.store(group="schema", name="eval", node=EvalConfig)
    cs.store(group="schema", name="compare", node=CompareConfig)
    cs.store(group="schema/mlflow", name="mlflow", node=MLflowConfig)
    cs.store(group="schema/eval", name="eval", node=EvalSettings)
    cs.store(group="schema/executor", name="executor", node=ExecutorSettings)
    cs.store(group="schema", name="train", node=TrainConfig)
    cs.store(group="schema", name="tune", node=TuneConfig)
    cs.store(group="schema", name="front", node=FrontConfig)
    cs.store(group="schema", name="robustness", node=RobustnessConfig)
    cs.store(group="schema/env", name="env", node=EnvConfig)
    cs.store(group="schema/trainer", name="trainer", node=TrainerConfig)
    cs.store(group="schema/vehicle", name="vehicle", node=VehicleConfig)
    cs.store(group="schema/trajectory", name="helix", node=HelixConfig)
    cs.store(group="schema/disturbance", name="disturbance", node=DisturbanceConfig)
    cs.store(group="schema/noise", name="noise", node=NoiseConfig)
    cs.store(group="schema/sim", name="sim", node=SimConfig)
    for name, schema in CONTROLLER_SCHEMAS.items():
        cs.store(group="schema/controller", name=name, node=schema)
