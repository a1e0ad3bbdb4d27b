"""Everything checked before a run command creates a run: each job composed, validated and its
controllers built; the launcher, the objective and the working folder. A failure is BadInput."""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from auvctl.app.errors import BadInput
from auvctl.app.jobs.sweep import Objective
from auvctl.app.registry import COMMANDS
from auvctl.app.session import RUNS_DIR

if TYPE_CHECKING:
    from auvctl.tracking import Tracker

SHOW_CHECKS_FROM = 20  # jobs: a sweep this large shows its checking as a bar


def config_error_message(exc: BaseException, command: str | None = None, job: Sequence[str] = ()) -> str | None:
    """One line for a configuration error (key, value, rule); None if ``exc`` is not one. An
    unknown key or group option names the nearest valid one, as :mod:`auvctl.app.names` does
    before composing (``command`` and ``job``: the composition's, for the override as typed)."""
    from hydra.errors import HydraException, MissingConfigException
    from omegaconf.errors import MissingMandatoryValue, OmegaConfBaseException

    from auvctl.app import names
    from auvctl.errors import ConfigError

    chain, cur = [], exc
    while cur is not None and cur not in chain:
        chain.append(cur)
        cur = cur.__cause__ or cur.__context__
    for err in chain:
        if isinstance(err, ConfigError):
            return str(err)
    for err in chain:
        if isinstance(err, MissingConfigException) and err.missing_cfg_file:
            group, _, option = err.missing_cfg_file.rpartition("/")
            typed = next((o for o in job if names.group_of(o) == group and option in o.partition("=")[2].split(",")),
                         f"{group}={option}")
            return names.unknown_option(typed, group, option, sorted(err.options or []))
    for err in chain:
        if isinstance(err, MissingMandatoryValue) and getattr(err, "full_key", None):
            from auvctl.config.rules import MISSING_RULE

            return f"{err.full_key}: {MISSING_RULE}"
    for err in chain:
        if isinstance(err, OmegaConfBaseException):
            key = getattr(err, "full_key", None)
            text = str(getattr(err, "msg", err)).splitlines()[0]
            if key and ("not in struct" in text or _NOT_IN.match(text)):
                return names.unknown_key(_typed(job, key), key, _siblings(err, command, job, key))
            return f"{key}: {text}" if key else text
    for err in chain:
        if isinstance(err, HydraException):
            text = str(err).splitlines()[0]
            unmatched = _NO_MATCH.match(text)
            if unmatched and command is not None:  # neither a group of the defaults list nor a key
                key = unmatched.group(1)
                return names.unknown_key(_typed(job, key), key, names.root_names(command, list(job)))
            return text
    return None


_NOT_IN = re.compile(r"Key '[^']*' not in '")
_NO_MATCH = re.compile(r"Could not override '([^'@/.]+)'\. No match in the defaults list")


def _typed(job: Sequence[str], key: str) -> str:
    """The override of ``job`` that names ``key`` (or a key below it), as typed; else the key."""
    keys = [(o, o.lstrip("+~").partition("=")[0]) for o in job]
    return next((o for o, k in keys if k == key), None) or next((o for o, k in keys if k.startswith(key + ".")), key)


def _siblings(err: Any, command: str | None, job: Sequence[str], key: str) -> list[str]:
    """The valid keys beside the unknown ``key``: its schema's fields, or its parent node's keys
    (and at the root, the command's groups)."""
    import dataclasses

    from omegaconf import DictConfig

    from auvctl.app import names

    cls, parent = getattr(err, "object_type", None), getattr(err, "parent_node", None)
    if isinstance(cls, type) and dataclasses.is_dataclass(cls):
        found = [f.name for f in dataclasses.fields(cls)]
    elif isinstance(parent, DictConfig):
        found = [str(k) for k in parent.keys()]
    else:
        found = []
    if "." not in key and command is not None:
        found += names.root_names(command, list(job))
    return found


# A job's composition kept for its run (two DictConfigs) is ~360 KB (measured 2026-12-25): past
# this many jobs only job 0's is kept, and each other job is composed again when it runs.
KEPT_COMPOSITIONS = 256


@dataclass(frozen=True)
class CheckedJob:
    """A job composed once and validated: ``config`` its schema objects (the values the checks
    passed), ``node`` the DictConfig the job runs (the jobs auvctl runs itself run it as it is),
    ``whole`` the same composition with Hydra's own node (the launcher, the job's folders); both
    None past KEPT_COMPOSITIONS jobs (:meth:`composed` makes them again)."""

    config: Any
    command: str
    overrides: tuple[str, ...]
    node: Any = None
    whole: Any = None

    @property
    def hydra(self) -> Any:
        return self.whole.hydra

    def composed(self) -> CheckedJob:
        from auvctl.compose import compose_job

        node, whole, cfg = compose_job(self.command, self.overrides)
        return CheckedJob(cfg, self.command, self.overrides, node, whole)


def check_jobs(command: str, jobs: list[list[str]], tracker: Tracker | None = None) -> list[CheckedJob]:
    """Compose and validate every job before any runs; the first bad one raises BadInput.
    ``tracker`` fetches the ``runs:/`` policies the jobs name (in-process when None)."""
    configs = []
    with _checking_bar(len(jobs)) as advance:
        for k, job in enumerate(jobs):
            configs.append(_check_job(command, job, jobs, tracker, keep=k == 0 or len(jobs) <= KEPT_COMPOSITIONS))
            advance()
    return configs


@contextmanager
def _checking_bar(total: int) -> Iterator[Callable[[], None]]:
    """A bar on stderr while a large sweep's jobs are checked (nothing for a few)."""
    if total < SHOW_CHECKS_FROM:
        yield lambda: None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from auvctl.app.report import stderr_console

    with Progress(TextColumn("checking the sweep's jobs"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=stderr_console(), transient=True, auto_refresh=False) as bar:
        task = bar.add_task("check", total=total)
        yield lambda: bar.update(task, advance=1, refresh=True)


def _check_job(command: str, job: list[str], jobs: list[list[str]], tracker: Tracker | None,
               keep: bool = True) -> CheckedJob:
    """One job composed and validated (its composition ``keep``-t); BadInput naming the job if it is bad."""
    from auvctl.compose import compose_job
    from auvctl.control import build_controller
    from auvctl.sim import Scenario
    from auvctl.tracking import Tracker

    try:
        node, whole, cfg = compose_job(command, job)
        scenario = Scenario.from_config(cfg)  # cross-group rules (reference pitch vs limit)
        fetch = (tracker or Tracker()).artifact_fetcher(cfg.mlflow.tracking_uri)  # where runs:/ policies are
        for key, controller in COMMANDS[command].controllers(cfg).items():
            build_controller(controller, scenario, fetch, key)  # its own model; a policy that loads; a _target_
        COMMANDS[command].run_checks(cfg, scenario, fetch)
        check_local_folders(cfg)
    except Exception as exc:  # noqa: BLE001 - every composition error becomes one message
        message = config_error_message(exc, command, job) or _null_parent_message(command, job, exc)
        if message is None:
            raise
        where = f" (job {' '.join(job)})" if len(jobs) > 1 else ""
        raise BadInput(message + where) from exc
    return CheckedJob(cfg, command, tuple(job), node if keep else None, whole if keep else None)


def _null_parent_message(command: str, job: list[str], exc: BaseException) -> str | None:
    """OmegaConf asserts (rather than raises a ConfigKeyError) when an override sets a key
    inside a node that is null, e.g. controller.model.mass=11 while controller.model is null:
    name that override and its null parent."""
    if not (isinstance(exc, AssertionError) and "Unexpected type for root" in str(exc)):
        return None
    from omegaconf import OmegaConf

    from auvctl.compose import compose_raw

    for override in job:
        key, sep, _ = override.partition("=")
        if not sep or key.startswith(("+", "~", "hydra")) or "." not in key or "/" in key:
            continue
        parent = key.rpartition(".")[0]
        try:
            node = compose_raw(command, [o for o in job if o != override])
        except Exception:  # noqa: BLE001 - another override is at fault: keep looking
            continue
        if OmegaConf.select(node, parent, default="missing") is None:
            hint = " (e.g. +vehicle@controller.model=paper first)" if parent.endswith(".model") else ""
            return f"{override}: {parent} is null, so it has no key {key.rpartition('.')[2]}: set {parent} itself{hint}"
    return None


def check_workspace(command: str = "", multirun: bool = False) -> None:
    """runs/ takes the outputs, checkpoints and the default store: refuse one that cannot be
    written, and the folders below it that ``command`` writes (a read-only mount there failed
    the command only once it wrote)."""
    import tempfile

    folder = RUNS_DIR if RUNS_DIR.is_dir() else Path(".")  # (not created here: bad input creates nothing)
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise BadInput(f"{RUNS_DIR}/ cannot be written ({exc.strerror}): auvctl keeps its outputs, checkpoints "
                       "and local store there; run it in a folder you can write") from None
    written = {"multirun": "sweep's Hydra outputs"} if multirun else {"outputs": "run's Hydra output"}
    if command == "train":
        written["checkpoints"] = "training checkpoints"
    for sub, what in written.items():
        if (RUNS_DIR / sub).is_dir() and (why := unwritable(RUNS_DIR / sub)) is not None:
            raise BadInput(f"{RUNS_DIR / sub}/: {why}; auvctl writes the {what} there")


def unwritable(folder: Path) -> str | None:
    """Why ``folder`` (to be created if missing) cannot take files, or None: a temporary folder is
    made in its nearest existing ancestor and removed (as root, permissions say nothing of /proc
    or a read-only mount: only trying does). Leaves nothing."""
    import tempfile

    folder = Path(folder)
    if len(str(folder.absolute())) > 3000 or any(len(part) > 255 for part in folder.parts):
        return "the path is too long (a name of at most 255 characters, 3,000 in all)"
    existing = folder.absolute()
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return f"{existing} is not a folder"
    try:
        Path(tempfile.mkdtemp(dir=existing, prefix=".auvctl-check-")).rmdir()
    except OSError as exc:
        return f"{existing} cannot be written ({exc.strerror})"
    return None


def check_local_folders(cfg: Any) -> None:
    """The local folders the job will write into that are not runs/ (checked by
    check_workspace): mlflow.artifact_root, tune.output_dir (ConfigError naming the key)."""
    from auvctl.errors import ConfigError

    folders = {"mlflow.artifact_root": cfg.mlflow.artifact_root}
    if hasattr(cfg, "tune"):
        folders["tune.output_dir"] = cfg.tune.output_dir
    for key, value in folders.items():
        if value is None or ("://" in str(value) and not str(value).startswith("file://")):
            continue  # (a remote artifact store: the server's to check)
        if (why := unwritable(Path(str(value).removeprefix("file://")))) is not None:
            raise ConfigError(key, value, f"must be a folder auvctl can write: {why}")


REMOTE_EXECUTORS = ("slurm", "ray")  # a multirun's jobs on other machines: their runs go to a tracking server


def check_sweep_executor(configs: list[Any], runs_dir: Any) -> None:
    """Where a multirun's jobs run (``executor``, the same in every job) can run them: Ray or
    submitit installed, SLURM here for slurm, parameters submitit takes, a folder for its files;
    on other machines (slurm, ray), a tracking server every node reaches."""
    def refuse(key: str, value: Any, rule: str) -> None:
        from auvctl.errors import ConfigError

        raise BadInput(str(ConfigError(key, value, rule)))

    cfg = configs[0]
    executor = cfg.executor
    other = next((k for k, c in enumerate(configs) if c.executor != executor), None)
    if other is not None:
        theirs = configs[other].executor
        field = next(f for f in ("name", "jobs", "submitit", "ray") if getattr(theirs, f) != getattr(executor, f))
        refuse(f"executor.{field}", f"{getattr(executor, field)} in job 0, {getattr(theirs, field)} in job {other}",
               "must be the same in every job of a multirun (it says where the jobs run)")
    refused = executor_refusal(cfg, runs_dir, "runs a multirun's jobs on other machines, which need a tracking "
                               "server they all reach")
    if refused is not None:
        refuse(*refused)


def executor_refusal(cfg: Any, runs_dir: Path, remote_need: str | None = None) -> tuple[str, Any, str] | None:
    """Why ``cfg.executor`` cannot run work here, as (key, value, rule), or None: what
    :func:`auvctl.app.executors.check_executor` says, a submitit folder auvctl cannot write and,
    where the work logs runs from other machines (``remote_need``, said in the rule), a store
    that is no tracking server (ray, slurm)."""
    from auvctl.app.executors import SUBMITIT_CLUSTERS, check_executor
    from auvctl.tracking import tracking_uri

    executor = cfg.executor
    if (refused := check_executor(executor)) is not None:
        return refused
    if executor.name in SUBMITIT_CLUSTERS and (why := unwritable(runs_dir / "submitit")) is not None:
        return "executor.name", executor.name, f"writes its jobs' pickles and logs in {runs_dir / 'submitit'}/: {why}"
    uri = tracking_uri(cfg.mlflow.tracking_uri)
    if remote_need and executor.name in REMOTE_EXECUTORS and not uri.startswith(("http://", "https://")):
        return ("executor.name", executor.name, f"{remote_need}, not {uri}: start `mlflow server` and set "
                "mlflow.tracking_uri=http://HOST:5000 (sqlite on a shared file system is unsafe)")
    return None


def check_objective(command: str, objective: Objective, configs: list[Any]) -> None:
    """A compare sweep's --of names a controller every job compares."""
    if objective.controller is None:
        return
    if command != "compare":
        raise BadInput(f"--of={objective.controller}: names a controller of a compare (--command compare)")
    for cfg in configs:
        if objective.controller not in cfg.controllers:
            raise BadInput(f"--of={objective.controller}: not among the compared controllers "
                           f"({', '.join(cfg.controllers)})")
