"""`auvctl front`: the constant-gain front, Optuna's multi-objective search of a law's constant gains.

Does a learned gain schedule (DIISMC) beat every constant gain, and where? A trial is one set of
constant gains of ``controller`` (IISMC or SMC; each gain shared by the six DOFs, as the DIISMC
policy sets them), drawn from ``front.search`` (wider than Table 3 by default) and evaluated on
the evaluation scenario over ``eval.seeds`` seeds; its values are the two ``front.objectives``
(default pose_rms and chattering), both minimized. NSGA-II (``front.sampler``) asks a generation
of ``front.population`` trials at once, and the whole generation, every trial on every seed, is
one batched call of the engine (:func:`auvctl.evaluation.evaluate_gain_sets`, statistics only).
A trial that diverges on any seed is pruned. The reference controllers (``references``: Table 3's
SMC and IISMC, DIISMC with the shipped policy and with ``policy=`` if another is given) are
evaluated on the same scenario and seeds and placed on the front.

The study lives in ``front.storage`` (``sqlite:///runs/optuna.db``, beside `auvctl tune`'s) under
``front.study``: the same command again adds ``n_trials`` more. Optuna's own bookkeeping on an
sqlite store costs ~0.25 s a trial when a generation's trials are asked at once (every ask reads
the running ones back), so the search runs on an in-memory copy of the study and each finished
generation is written to the store in one go: an interrupted search keeps its finished
generations. ``front.save`` (``--save N``) writes completed trials as controller options,
``<front.output_dir>/front_<study>_<trial>.yaml`` (``controller=front_<study>_<trial>``).

One MLflow run per command, no child runs: ``tables/front`` (every trial: gains, the objectives,
the other statistics, its Pareto rank, whether it is on the front), ``tables/references`` and
``figures/pareto_front.png``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from auvctl.app.jobs.studies import load_stored_study, open_storage
from auvctl.config.library import controller_name
from auvctl.control import build_controller
from auvctl.errors import ConfigError
from auvctl.evaluation import Evaluation, evaluate, evaluate_gain_sets, json_number, split_seeds
from auvctl.options import OBJECTIVES
from auvctl.sim import Scenario
from auvctl.tracking import artifact_fetcher  # (in-process: the library's calls; jobs pass their session's)

if TYPE_CHECKING:
    from auvctl.app.session import Session
    from auvctl.control.policy import Fetch

SAVED_PREFIX = "front_"
STATISTICS = OBJECTIVES  # kept for every trial
IDENTITY_ATTR = "auvctl_front"  # the study's user attribute: what its trials were made with
KEPT_ATTR = "auvctl"  # a trial's user attribute: its statistics (and a pruned one's reason)


# --- non-dominated sorting (both objectives minimized) ---------------------------------------


def dominates(a: Any, b: Any) -> bool:
    """``a`` dominates ``b``: no worse in every objective and better in at least one."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(a <= b) and np.any(a < b))


def pareto_ranks(points: Any) -> np.ndarray:
    """Each point's Pareto rank, all objectives minimized: 1 for the non-dominated points, 2 for
    those dominated only by rank-1 points, and so on; 0 for a point with a non-finite value
    (ranked nowhere). Equal points share a rank. ``points``: (n, m)."""
    values = np.asarray(points, dtype=float)
    if values.ndim == 1:  # one objective
        values = values[:, None]
    ranks = np.zeros(len(values), dtype=int)
    left = np.flatnonzero(np.all(np.isfinite(values), axis=1))
    rank = 0
    while left.size:
        rank += 1
        v = values[left]
        # dominated[i, j]: point j dominates point i
        no_worse = np.all(v[None, :, :] <= v[:, None, :], axis=2)
        better = np.any(v[None, :, :] < v[:, None, :], axis=2)
        first = ~np.any(no_worse & better, axis=1)
        ranks[left[first]] = rank
        left = left[~first]
    return ranks


def non_dominated(points: Any) -> np.ndarray:
    """A mask of the non-dominated points (rank 1 of :func:`pareto_ranks`)."""
    return pareto_ranks(points) == 1


def ranks_across(families: dict[str, Any]) -> dict[str, np.ndarray]:
    """Each family's points ranked among all families' together (:func:`pareto_ranks` of the
    union): rank 1, a point no point of any family dominates. ``families``: name -> (n, m)."""
    names = list(families)
    parts = [np.asarray(families[n], dtype=float).reshape(-1, 2) for n in names]
    ranks = pareto_ranks(np.concatenate(parts)) if parts else np.zeros(0, dtype=int)
    bounds = np.cumsum([0, *(len(p) for p in parts)])
    return {n: ranks[bounds[i]:bounds[i + 1]] for i, n in enumerate(names)}


# --- the study ---------------------------------------------------------------------------------


def family_label(cfg: Any) -> str:
    """scalar, per_dof, phases2, phases3_per_dof, ...: the family and its K."""
    family = cfg.front.family.value
    return family.replace("phases", f"phases{cfg.front.phases}") if family.startswith("phases") else family


def study_name(cfg: Any) -> str:
    first, second = cfg.front.objectives
    family = "" if cfg.front.family.value == "scalar" else f"{family_label(cfg)}_"
    return cfg.front.study or f"front_{cfg.controller.name}_{family}{first}_{second}"


DOFS = ("x", "y", "z", "phi", "theta", "psi")


def search_space(cfg: Any) -> dict[str, Any]:
    """A trial's parameters as Optuna distributions, by family (model.md §6.8): the searched gains
    the controller has (SMC has no mu, beta, a), ``<gain>`` shared by the six DOFs or
    ``<gain>.<dof>`` per DOF; a phases family has them for phase 1 and as ``p<i>.<gain>...``
    for phase i = 2 ... K, with ``p<i>.at``, its start time, log-uniform in front.switch_times
    (the start times are sorted when the schedule is built: phases in order of their starts)."""
    from optuna.distributions import FloatDistribution

    family = cfg.front.family.value
    gains = {name: (float(lo), float(hi), name in cfg.front.log)
             for name, (lo, hi) in cfg.front.search.items() if hasattr(cfg.controller, name)}
    per_dof = family.endswith("per_dof")
    one_phase = {f"{name}.{dof}" if per_dof else name: bounds for name, bounds in gains.items()
                 for dof in (DOFS if per_dof else DOFS[:1])}
    space = {k: FloatDistribution(lo, hi, log=log) for k, (lo, hi, log) in one_phase.items()}
    if family.startswith("phases"):
        low, high = (float(t) for t in cfg.front.switch_times)
        high = min(high, float(cfg.sim.duration))  # (a phase that would start after the run never does)
        for i in range(2, cfg.front.phases + 1):
            space[f"p{i}.at"] = FloatDistribution(low, high, log=True)
            space.update({f"p{i}.{k}": FloatDistribution(lo, hi, log=log) for k, (lo, hi, log) in one_phase.items()})
    return space


PHASE_KEY = re.compile(r"p(\d+)\.(.+)")  # p<i>.<gain>[.<dof>] or p<i>.at: phase i's (i >= 2)


def controller_fields(params: dict[str, float], duration: float | None = None) -> dict[str, Any]:
    """A trial's parameters as the controller config's fields: each gain a number or 6 (per DOF),
    and, for a phases family, ``phases`` ([{at: t, <gain>: value, ...}] in order of their start
    times; with ``duration``, a phase starting at or after the run's end is left out: it never
    starts)."""
    by_phase: dict[int, dict[str, Any]] = {}
    for key, value in params.items():
        match = PHASE_KEY.fullmatch(key)
        phase, name = (int(match[1]), match[2]) if match else (1, key)
        gain, _, dof = name.partition(".")
        fields = by_phase.setdefault(phase, {})
        if dof:
            fields.setdefault(gain, [0.0] * 6)[DOFS.index(dof)] = float(value)
        else:
            fields[gain] = float(value)
    fields = by_phase.pop(1, {})
    if by_phase:
        phases = sorted(by_phase.values(), key=lambda p: p["at"])
        fields["phases"] = [{"at": p["at"], **{k: v for k, v in p.items() if k != "at"}} for p in phases
                            if duration is None or p["at"] < duration]
    return fields


def _bounds(space: dict[str, Any]) -> dict[str, list[float]]:
    return {k: [d.low, d.high] for k, d in space.items()}


def study_identity(cfg: Any) -> dict[str, Any]:
    """What makes a study's trials comparable: the law, objectives, search space, seeds and every
    other value of the config (the searched gains, the search's own settings, the references and
    the tracking store aside)."""
    from auvctl.app.jobs.evaluate import what_computes

    space = search_space(cfg)
    rest = what_computes(cfg, ("front", "n_trials", "mlflow", "references", "policy"))
    searched = {k.split(".")[-1] for k in space} | {"phases"}  # (per-DOF and phase parameters by their gain)
    rest["controller"] = {k: v for k, v in rest["controller"].items() if k not in space and k not in searched}
    digest = hashlib.sha256(json.dumps(rest, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return {"controller": cfg.controller.name, "objectives": list(cfg.front.objectives),
            "family": family_label(cfg), "search": _bounds(space), "log": sorted(k for k, d in space.items() if d.log),
            "seeds": cfg.eval.seed_list(), "config": digest}


def _load_stored(cfg: Any) -> Any | None:
    """The stored study of this name, or None (no store, or no such study). Creates nothing."""

    return load_stored_study("front.storage", cfg.front.storage, study_name(cfg))


def check_front(cfg: Any, scenario: Scenario | None = None, fetch: Fetch | None = None) -> None:
    """Before any run: every reference controller builds (a DIISMC's policy loads), a stored
    study of this name is a front made with this config's settings, and every trial
    ``front.save`` names is a completed trial of it (ConfigError otherwise, naming the key)."""
    import optuna

    from auvctl.app.jobs.evaluate import check_chunks

    check_chunks(cfg)  # (its generations go where the executor runs chunks)
    scenario = scenario or Scenario.from_config(cfg)
    for ref_name, ctrl in reference_configs(cfg).items():
        try:
            build_controller(ctrl, scenario, fetch or artifact_fetcher(cfg.mlflow.tracking_uri),
                             f"references.{ref_name}")
        except ConfigError as exc:  # named as the references' key, not the searched controller's
            key = exc.key.replace("controller.", f"references.{ref_name}.", 1) if exc.key.startswith(
                "controller.") else exc.key
            raise ConfigError(key, exc.value, exc.rule) from None
    name = study_name(cfg)
    study = _load_stored(cfg)
    if study is not None:
        stored = study.user_attrs.get(IDENTITY_ATTR)
        if len(study.directions) != 2 or stored is None:
            raise ConfigError("front.study", name, "is a study of another kind in front.storage (auvctl tune's?); "
                                                   "choose another front.study")
        identity = study_identity(cfg)
        if stored != identity:
            changed = ", ".join(k for k in identity if stored.get(k) != identity[k])
            raise ConfigError("front.study", name, f"was made with another {changed}: its trials would not "
                              "compare; choose another front.study (or the settings it was made with)")
    if cfg.front.save:
        trials = [] if study is None else study.get_trials(deepcopy=False)
        complete = {t.number for t in trials if t.state == optuna.trial.TrialState.COMPLETE}
        missing = [n for n in cfg.front.save if n not in complete]
        if missing:
            where = (f"study {name} has no trials yet" if not trials else
                     f"study {name} has {len(trials)} trials, {len(complete)} of them completed")
            raise ConfigError("front.save", list(cfg.front.save),
                              f"trial {missing[0]} is not a completed trial ({where})")


def _sampler(cfg: Any, before: int) -> Any:
    """Seeded by the study's size too: a resumed study goes on sampling where it was."""
    import optuna

    seed = cfg.front.sampler_seed + before
    if cfg.front.sampler.value == "cmaes":
        raise ValueError("CMA-ES searches under a cap: see search_under_caps")
    if cfg.front.sampler.value == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, constant_liar=True)
    return optuna.samplers.NSGAIISampler(population_size=cfg.front.population, seed=seed)


# --- evaluation ----------------------------------------------------------------------------------


def trial_outcome(ev: Evaluation, objectives: list[str]) -> tuple[list[float] | None, dict[str, Any]]:
    """A trial's two values (None when it is pruned) and what it keeps, one user attribute (each
    costs the store a write): its statistics, and why it was pruned."""
    summary = ev.summary()
    kept: dict[str, Any] = {k: json_number(summary[k]) for k in STATISTICS}
    values = [float(summary[o]) for o in objectives]
    if ev.status != "completed" or not all(math.isfinite(v) for v in values):
        kept["reason"] = ev.reason or f"{objectives} are {values}"
        return None, kept
    return values, kept


def evaluate_gain_batch(cfg: Any, scenario: Scenario, params: list[dict[str, float]],
                        seeds: list[int], map_chunks: Any = None) -> list[Evaluation]:
    """Each gain set on ``controller`` over ``seeds``, all in one batched engine call; with
    ``map_chunks`` (eval.chunks > 1: the executor's map), the gain sets split into
    ``eval.chunks`` consecutive shares, a batched call each where the executor runs them."""
    controllers = [build_controller(dataclasses.replace(cfg.controller, **controller_fields(p)), scenario)
                   for p in params]  # fixed gains or an open-loop schedule
    name = cfg.controller.name
    if map_chunks is None or cfg.eval.chunks < 2 or len(controllers) < 2:
        return evaluate_gain_sets(scenario, controllers, [seeds] * len(controllers), name, record=False)
    shares = split_seeds(list(range(len(controllers))), cfg.eval.chunks)  # (indices: any list splits alike)
    calls = [(scenario, [controllers[i] for i in share], [seeds] * len(share), name, False) for share in shares]
    return [ev for part in map_chunks(evaluate_gain_sets, calls) for ev in part]


def search(cfg: Any, scenario: Scenario, stored: Any, n_trials: int, seeds: list[int],
           progress: Any = None, map_chunks: Any = None) -> None:
    """Add ``n_trials`` trials to ``stored``: batches of ``front.population`` asked from an
    in-memory copy of the study, each batch one engine call (or ``eval.chunks`` calls through
    ``map_chunks``: :func:`evaluate_gain_batch`), then written to the store."""
    import optuna

    space = search_space(cfg)
    objectives = list(cfg.front.objectives)
    finished = [t for t in stored.get_trials(deepcopy=False) if t.state.is_finished()]
    work = optuna.create_study(directions=["minimize", "minimize"], sampler=_sampler(cfg, len(finished)))
    work.add_trials(finished)
    done = 0
    while done < n_trials:
        t0 = time.perf_counter()
        asked = [work.ask(space) for _ in range(min(cfg.front.population, n_trials - done))]
        evaluations = evaluate_gain_batch(cfg, scenario, [t.params for t in asked], seeds, map_chunks)
        pruned = 0
        for trial, ev in zip(asked, evaluations, strict=True):
            values, kept = trial_outcome(ev, objectives)
            trial.set_user_attr(KEPT_ATTR, kept)
            if values is None:
                pruned += 1
                work.tell(trial, state=optuna.trial.TrialState.PRUNED)
            else:
                work.tell(trial, values)
        everything = work.get_trials(deepcopy=False)
        stored.add_trials([everything[t.number] for t in asked])
        done += len(asked)
        if progress is not None:
            progress(done, n_trials, len(asked), pruned, time.perf_counter() - t0)


CAP_ATTR = "auvctl_cap"  # a CMA-ES trial's user attribute: the cap on the second objective it searched under
CAP_PENALTY = 20.0  # a trial over the cap by a fraction f counts as objective 1 x (1 + CAP_PENALTY f)
DIVERGED_VALUE = 1e6  # what CMA-ES is told of a diverged trial (it ranks, so only the order matters)


def capped_value(values: list[float] | None, cap: float) -> float:
    """The single objective CMA-ES minimizes under a cap on the second: the first objective,
    raised in proportion to how far the second exceeds the cap (continuous at the cap)."""
    if values is None:
        return DIVERGED_VALUE
    first, second = values
    return first * (1.0 + CAP_PENALTY * max(0.0, second / cap - 1.0))


def search_under_caps(cfg: Any, scenario: Scenario, stored: Any, n_trials: int, seeds: list[int],
                      caps: list[float], progress: Any = None, map_chunks: Any = None) -> None:
    """CMA-ES (Optuna's, with ``front.population`` trials a generation, each one engine call)
    on the first objective under each cap on the second in turn, ``n_trials`` split evenly
    among the caps. Every trial joins the two-objective study with both its values; a cap
    already searched in the study starts again from its best trial under that cap."""
    import optuna

    space = search_space(cfg)
    objectives = list(cfg.front.objectives)
    finished = [t for t in stored.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    shares = [n_trials // len(caps) + (1 if i < n_trials % len(caps) else 0) for i, _ in enumerate(caps)]
    done = 0
    for c, (cap, share) in enumerate(zip(caps, shares, strict=True)):
        if not share:
            continue
        feasible = [t for t in finished if t.values[1] <= cap and set(t.params) == set(space)]
        best = min(feasible, key=lambda t: t.values[0]).params if feasible else None
        sampler = optuna.samplers.CmaEsSampler(x0=best, popsize=cfg.front.population, n_startup_trials=0,
                                               seed=cfg.front.sampler_seed + len(finished) + c,
                                               warn_independent_sampling=False)
        work = optuna.create_study(direction="minimize", sampler=sampler)
        left = share
        while left:
            t0 = time.perf_counter()
            asked = [work.ask(space) for _ in range(min(cfg.front.population, left))]
            evaluations = evaluate_gain_batch(cfg, scenario, [t.params for t in asked], seeds, map_chunks)
            pruned, made = 0, []
            for trial, ev in zip(asked, evaluations, strict=True):
                values, kept = trial_outcome(ev, objectives)
                work.tell(trial, capped_value(values, cap))
                pruned += values is None
                made.append(optuna.trial.create_trial(
                    params=trial.params, distributions=space, values=values,
                    state=optuna.trial.TrialState.PRUNED if values is None else optuna.trial.TrialState.COMPLETE,
                    user_attrs={KEPT_ATTR: kept, CAP_ATTR: float(cap)}))
            stored.add_trials(made)
            left -= len(asked)
            done += len(asked)
            if progress is not None:
                progress(done, n_trials, len(asked), pruned, time.perf_counter() - t0)


def search_caps(cfg: Any, references: dict[str, tuple[Any, Evaluation]], objectives: list[str]) -> list[float]:
    """front.caps, or the second objective of every reference that completed (sorted, distinct)."""
    if cfg.front.caps is not None:
        return [float(c) for c in cfg.front.caps]
    values = {float(ev.summary()[objectives[1]]) for _, ev in references.values() if ev.status == "completed"}
    return sorted(v for v in values if math.isfinite(v) and v > 0) or [math.inf]  # (none: no cap)


def reference_configs(cfg: Any) -> dict[str, Any]:
    """The controllers placed on the front: ``references``, and DIISMC with the shipped policy
    beside one whose policy is another (``policy=``)."""
    from auvctl.config.library import DIISMCConfig

    out: dict[str, Any] = {}
    shipped = any(isinstance(c, DIISMCConfig) and c.policy == "shipped" for c in cfg.references.values())
    for name, ctrl in cfg.references.items():
        if isinstance(ctrl, DIISMCConfig) and ctrl.policy != "shipped" and not shipped:
            out[f"{name}_shipped"] = dataclasses.replace(ctrl, policy="shipped")
            shipped = True
        out[name] = ctrl
    return out


def reference_label(name: str, ctrl: Any) -> str:
    """A reference's name on the figure: a DIISMC's with its policy."""
    policy = getattr(ctrl, "policy", None)
    return name if policy is None else f"{name} ({policy})"


def evaluate_references(cfg: Any, scenario: Scenario, seeds: list[int],
                        fetch: Fetch | None = None) -> dict[str, tuple[Any, Evaluation]]:
    fetch = fetch or artifact_fetcher(cfg.mlflow.tracking_uri)
    return {name: (ctrl, evaluate(scenario, build_controller(ctrl, scenario, fetch), seeds, name))
            for name, ctrl in reference_configs(cfg).items()}


# --- tables ---------------------------------------------------------------------------------------


def kept(trial: Any) -> dict[str, Any]:
    return trial.user_attrs.get(KEPT_ATTR) or {}


def front_table(trials: list[Any], space: dict[str, Any], objectives: list[str]) -> pd.DataFrame:
    """Every trial: state, gains, the two objectives, its Pareto rank (1: on the front; 0 and
    None: pruned), on_front, the other statistics and a pruned trial's reason."""
    import optuna

    complete = optuna.trial.TrialState.COMPLETE
    rows = []
    for t in trials:
        ok = t.state == complete
        rows.append({"trial": t.number, "state": t.state.name.lower(), **{k: t.params.get(k) for k in space},
                     **{o: (t.values[i] if ok else None) for i, o in enumerate(objectives)},
                     **{f"stat.{k}": kept(t).get(k) for k in STATISTICS if k not in objectives},
                     "reason": kept(t).get("reason", "")})
    frame = pd.DataFrame(rows, columns=["trial", "state", *space, *objectives,
                                        *(f"stat.{k}" for k in STATISTICS if k not in objectives), "reason"])
    points = frame[objectives].to_numpy(dtype=float) if len(frame) else np.zeros((0, 2))
    ranks = pareto_ranks(points)
    frame.insert(3 + len(space), "rank", pd.Series([int(r) if r else None for r in ranks], index=frame.index,
                                                   dtype=object))
    frame.insert(4 + len(space), "on_front", ranks == 1)
    return frame.set_index("trial")


def compare_to_front(point: list[float], table: pd.DataFrame, objectives: list[str]) -> dict[str, Any]:
    """Where a controller stands against the trials: how many dominate it, and the front's
    ``objectives[0]`` at its ``objectives[1]`` (the best of the trials no worse in the second),
    with its own as a % reduction of that (> 0: it beats every constant gain there)."""
    first, second = objectives
    done = table[table.state == "complete"]
    values = done[[first, second]].to_numpy(dtype=float)
    dominated_by = int(sum(dominates(v, point) for v in values))
    within = done[done[second] <= point[1]]
    best = float(within[first].min()) if len(within) else None
    return {"dominated_by": dominated_by, "dominated": dominated_by > 0,
            f"front_{first}_at_its_{second}": best,
            "vs_front_pct": None if best is None or best == 0 else 100.0 * (best - point[0]) / best}


def _records(frame: pd.DataFrame) -> list[dict[str, Any]]:
    def value(v: Any) -> Any:
        if isinstance(v, (bool, np.bool_)):
            return bool(v)
        if isinstance(v, (float, np.floating)):
            return json_number(v)
        if isinstance(v, np.integer):
            return int(v)
        return v
    return [{"trial": int(idx), **{k: value(v) for k, v in row.items()}} for idx, row in frame.iterrows()]


# --- the job ----------------------------------------------------------------------------------------


def front_job(session: Session, cfg_node: Any, overrides: list[str]) -> dict[str, Any]:
    import optuna

    from auvctl.app.jobs.evaluate import config_objects, config_record, open_job_run
    from auvctl.app.jobs.tune import write_controller_yaml
    from auvctl.app.report import stderr_console

    cfg, container = config_objects(cfg_node)
    scenario = Scenario.from_config(cfg)
    fetch = session.fetcher(cfg.mlflow.tracking_uri)
    space, seeds = search_space(cfg), cfg.eval.seed_list()
    objectives, name, n_trials = list(cfg.front.objectives), study_name(cfg), cfg.trials_to_add()
    # our own line per trial instead; and a trial that an interrupt or a dead tracking process
    # stopped is Optuna's WARNING with a traceback: the command's one line says it (--debug shows it)
    optuna.logging.set_verbosity(optuna.logging.WARNING if session.debug else optuna.logging.ERROR)
    check_front(cfg, scenario, fetch)  # (again: the CLI checked before any run; the library may call this directly)
    stored = optuna.create_study(study_name=name, storage=open_storage(cfg.front.storage), load_if_exists=True,
                                 directions=["minimize", "minimize"])
    if IDENTITY_ATTR not in stored.user_attrs:
        stored.set_user_attr(IDENTITY_ATTR, study_identity(cfg))
    before = len(stored.get_trials(deepcopy=False))
    console = stderr_console()

    def progress(done: int, total: int, batch: int, pruned: int, wall: float) -> None:
        console.print(f"front: {done}/{total} trials ({batch} x {len(seeds)} seeds in {wall:.1f} s, "
                      f"{pruned} pruned), {time.perf_counter() - t0:.1f} s", soft_wrap=True)

    tags = {"controller": cfg.controller.name, "study": name, "objectives": " vs ".join(objectives),
            "family": family_label(cfg), "sampler": cfg.front.sampler.value}
    # the run is open while the search runs: an error or Ctrl-C there ends it FAILED or KILLED
    run_name = session.run_name("front", cfg.controller.name, overrides=overrides)
    with open_job_run(session, cfg, run_name, overrides, tags, session.parent_run_id) as run:
        config_record(container).write(run)
        # the references first: CMA-ES's caps are theirs by default
        references = evaluate_references(cfg, scenario, seeds, fetch)
        caps = search_caps(cfg, references, objectives)
        if n_trials:
            t0 = time.perf_counter()
            if cfg.front.sampler.value == "cmaes":
                console.print(f"front: CMA-ES on {objectives[0]} under {objectives[1]} <= "
                              f"{', '.join(f'{c:.6g}' for c in caps)}", soft_wrap=True)

            def run_search(map_chunks: Any = None) -> None:
                if cfg.front.sampler.value == "cmaes":
                    search_under_caps(cfg, scenario, stored, n_trials, seeds, caps, progress, map_chunks)
                else:
                    search(cfg, scenario, stored, n_trials, seeds, progress, map_chunks)

            if cfg.eval.chunks > 1:  # each generation split over the executor's workers
                from auvctl.app.executors import chunk_map

                with chunk_map(session.executor(cfg), session.runs_dir, cfg.eval.chunks) as map_chunks:
                    run_search(map_chunks)
            else:
                run_search()
        trials = stored.get_trials(deepcopy=False)
        table = front_table(trials, space, objectives)
        refs = {}
        for ref_name, (ctrl, ev) in references.items():
            summary = ev.summary()
            entry: dict[str, Any] = {"label": reference_label(ref_name, ctrl), "controller": controller_name(ctrl),
                                     "policy": getattr(ctrl, "policy", None), "status": ev.status,
                                     "reason": ev.reason, **{k: json_number(summary[k]) for k in STATISTICS}}
            if ev.status == "completed":
                entry.update(compare_to_front([summary[o] for o in objectives], table, objectives))
            refs[ref_name] = entry
        saved = []
        by_number = {t.number: t for t in trials}
        for number in cfg.front.save:
            trial = by_number[number]
            controller = f"{SAVED_PREFIX}{name}_{number}"
            values = ", ".join(f"{o} {v:.6g}" for o, v in zip(objectives, trial.values, strict=True))
            note = (f"auvctl front: study {name}, trial {number} of {len(trials)} "
                    f"({'on' if table.loc[number, 'on_front'] else 'off'} the front), {values} "
                    f"over {len(seeds)} seeds")
            scenario = [o for o in overrides if not o.lstrip("+~").startswith(SEARCH_ONLY)]
            path = write_controller_yaml(container, controller_fields(trial.params, cfg.sim.duration),
                                         Path(cfg.front.output_dir), controller, note, scenario)
            saved.append({"trial": number, "controller_yaml": str(path.resolve()), "use": f"controller={controller}",
                          **{o: json_number(v) for o, v in zip(objectives, trial.values, strict=True)}})
            run.log_files([path], "controller")
        on_front = table[table.on_front].sort_values(objectives[0])
        completed, pruned = int((table.state == "complete").sum()), int((table.state == "pruned").sum())
        run.log_table(table, "tables/front")
        if refs:
            run.log_table(pd.DataFrame(refs).T.rename_axis("reference"), "tables/references")
        metrics = {"trials": len(table), "completed": completed, "pruned": pruned, "front_size": len(on_front)}
        for ref_name, entry in refs.items():
            for key in (*objectives, "dominated_by", "vs_front_pct"):
                if isinstance(entry.get(key), (int, float)):
                    metrics[f"{ref_name}.{key}"] = float(entry[key])
        run.log_metrics(metrics)
        status = "completed" if completed or not len(table) else "diverged"
        reason = "" if status == "completed" else f"every trial of study {name} diverged"
        run.set_tags({"status": status, "reason": reason, "front": " ".join(str(n) for n in on_front.index)})
        if cfg.mlflow.log_figures:
            _log_figure(run, table, refs, objectives, name, len(seeds), [s["trial"] for s in saved], family_label(cfg),
                        cfg.figures)
        if status != "completed":
            run.fail(reason)
    result = {"study": name, "storage": cfg.front.storage, "controller": cfg.controller.name,
              "family": family_label(cfg), "caps": caps if cfg.front.sampler.value == "cmaes" else None,
              "objectives": objectives, "sampler": cfg.front.sampler.value, "population": cfg.front.population,
              "search": _bounds(space), "log": sorted(k for k, d in space.items() if d.log), "seeds": seeds,
              "trials_before": before, "trials_now": len(table), "pruned": pruned,
              "front": [int(n) for n in on_front.index],
              "trials": _records(table[["state", *space, *objectives, "rank", "on_front"]]),
              "references": refs, "saved": saved,
              "save_with": save_command(name, overrides)}
    return {"run_id": run.run_id, "status": status, "reason": reason, "controllers": {}, "front": result}


# Overrides that only steer the search (not what its trials ran): left out of the save command.
SEARCH_ONLY = ("n_trials=", "front.save=", "front.sampler=", "front.population=", "front.sampler_seed=", "front.caps=",
               "front.study=", "hydra.")


def save_command(study: str, overrides: list[str]) -> str:
    """The command that saves a trial of this study: its name, and the overrides its trials ran with."""
    kept = [o for o in overrides if not o.lstrip("+~").startswith(SEARCH_ONLY)]
    return " ".join(["auvctl front", f"--study {study}", *kept, "--save <trial>"])


def _log_figure(run: Any, table: pd.DataFrame, refs: dict[str, Any], objectives: list[str], study: str,
                n_seeds: int, saved: list[int], family: str, figures: Any) -> None:
    import tempfile

    from auvctl.figures.plots import FigureStyle, pareto_front, save_figure

    points = {entry["label"]: (entry[objectives[0]], entry[objectives[1]]) if entry["status"] == "completed"
              else None for entry in refs.values()}
    with tempfile.TemporaryDirectory(prefix="auvctl-front-") as folder:
        fig = pareto_front(_records(table), points, objectives, study, n_seeds, saved, family)
        run.log_files(save_figure(fig, Path(folder) / "pareto_front.png", FigureStyle.of(figures)), "figures")
