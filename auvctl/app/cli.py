"""The `auvctl` command line: the verbs, each a Typer command over its Hydra config.

A run verb turns its options into overrides and hands them to :func:`auvctl.app.launch.execute`,
which owns the run's life (checks, tracking, launching, the report). Only typer is imported up
front: ``auvctl --help`` stays fast.
"""

from __future__ import annotations

import os
import sys

import typer
from typer.core import TyperGroup

from auvctl.app.errors import BadInput, fail
from auvctl.app.jobs.sweep import Objective
from auvctl.app.launch import Lifetime, execute
from auvctl.app.overrides import merge_options, with_local_configs
from auvctl.app.registry import COMMANDS, SWEEP_COMMANDS
from auvctl.options import OBJECTIVES

RUN_SETTINGS = {"allow_extra_args": True, "ignore_unknown_options": True}
GROUP_OPTIONS = ("controller", "trainer")  # the verbs' options that stand for a group's option (--controller smc)
CONFIG_OF = {"sweep": "eval", "show": "simulate"}  # verbs whose config is their --command's (this by default)


class CheckedGroup(TyperGroup):
    """auvctl's verbs: the names a verb's overrides use (keys, group options) are checked as soon
    as its arguments are split, before typer converts any option (which loads pydantic) and long
    before Hydra, MLflow or matplotlib load. The verb checks them again, with everything else."""

    def parse_args(self, ctx: typer.Context, args: list[str]) -> list[str]:
        _names_first(self, ctx, list(args))
        return super().parse_args(ctx, args)


def _names_first(group: TyperGroup, ctx: typer.Context, args: list[str]) -> None:
    command, rest = group, args
    while isinstance(command, TyperGroup) and rest and not rest[0].startswith("-"):
        command, rest = command.get_command(ctx, rest[0]), rest[1:]
    if command is None or command.name not in COMMANDS and command.name not in CONFIG_OF:
        return
    try:
        verb = command.context_class(command, info_name=command.name, parent=ctx, **command.context_settings)
        opts, extra, _ = command.make_parser(verb).parse_args(args=rest)
    except Exception:  # noqa: BLE001 - a usage error: typer's own parse says it
        return
    if opts.get("help"):
        return
    config = str(opts.get("command") or CONFIG_OF[command.name]) if command.name in CONFIG_OF else command.name
    if config not in COMMANDS:
        return
    overrides = [token for token in extra if not token.startswith("-")]
    overrides += [f"{key}={opts[key]}" for key in GROUP_OPTIONS if isinstance(opts.get(key), str)]
    from auvctl.app.names import check_names  # (here: `auvctl --help` does without it)

    try:
        check_names(config, with_local_configs(overrides))
    except BadInput as exc:
        fail(str(exc), bool(opts.get("debug")), exc, as_json=bool(opts.get("as_json")), command=command.name)


app = typer.Typer(
    cls=CheckedGroup,
    add_completion=False,
    no_args_is_help=True,
    rich_markup_mode=None,
    help="Experiment runner for AUV trajectory-tracking control (Zhang et al. 2026): "
    "SMC, IISMC and DIISMC on a 6-DOF vehicle, every run tracked in MLflow. "
    "Run commands take Hydra overrides (controller.lam=8 vehicle.mass=12), -m/--multirun "
    "with sweeps (controller.lam=1,5,10) and --json.",
)
config_app = typer.Typer(no_args_is_help=True, help="Inspect the composed configuration.")
app.add_typer(config_app, name="config")


MULTIRUN = typer.Option(False, "--multirun", "-m", help="Run every combination of the sweep overrides.")
JSON = typer.Option(False, "--json", help="Print one JSON object (status, reason, run ids, statistics).")
DEBUG = typer.Option(False, "--debug", help="Show full tracebacks.")
CONTROLLER = typer.Option(None, "--controller", help="controller=<name>: smc | iismc | diismc, or a saved one "
                          "(runs/conf/controller); default: iismc")


@app.command(context_settings=RUN_SETTINGS)
def simulate(
    ctx: typer.Context,
    controller: str = CONTROLLER,
    seed: int = typer.Option(None, "--seed", help="seed=<n>: the noise seed; default: 0"),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """One closed-loop episode of the composed config (conf/simulate.yaml) [OVERRIDES]."""
    execute("simulate", ctx.args, {"controller": controller, "seed": seed}, multirun, as_json, debug,
            lifetime=ctx.obj)


@app.command("eval", context_settings=RUN_SETTINGS)
def evaluate(
    ctx: typer.Context,
    controller: str = CONTROLLER,
    seeds: int = typer.Option(None, "--seeds", help="eval.seeds=<n>: evaluate over seeds 0 ... n-1; default: 10"),
    resume: str = typer.Option(None, "--resume", help="Go on with chunked eval RUN_ID (eval.chunks > 1, stopped "
                                                      "or killed): only the chunks it did not finish run"),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """The evaluation scenario over eval.seeds noise seeds: Eq. 28 disturbance, noise, 20 s [OVERRIDES]."""
    resume = resume if resume is not None else next(
        (a.partition("=")[2] for a in ctx.args if a.lstrip("+").startswith("resume=")), None)
    if resume is not None:
        extra = [a for a in ctx.args if not a.startswith("-") and not a.lstrip("+").startswith("resume=")
                 and not a.startswith("mlflow.tracking_uri=")]
        if extra or controller is not None or seeds is not None or multirun:
            shown = " ".join(extra) or ("--controller" if controller is not None else
                                        "--seeds" if seeds is not None else "--multirun")
            fail(f"{shown}: --resume goes on with the eval's own config, in its own experiment; only "
                 "mlflow.tracking_uri may change", debug, BadInput(shown), as_json=as_json, command="eval")
    execute("eval", ctx.args, {"controller": controller, "eval.seeds": seeds,
                               "resume": resume if "resume=" not in " ".join(ctx.args) else None},
            multirun, as_json, debug, lifetime=ctx.obj)


@app.command(context_settings=RUN_SETTINGS)
def compare(
    ctx: typer.Context,
    seeds: int = typer.Option(None, "--seeds", help="eval.seeds=<n>: seeds 0 ... n-1; default: 10"),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """SMC, IISMC and DIISMC under identical conditions, in Table 4's layout beside the paper's [OVERRIDES]."""
    execute("compare", ctx.args, {"eval.seeds": seeds}, multirun, as_json, debug,
            lifetime=ctx.obj)


@app.command(context_settings=RUN_SETTINGS)
def sweep(
    ctx: typer.Context,
    command: str = typer.Option("eval", "--command", help="what each job runs: simulate | eval | compare"),
    objective: str = typer.Option("mean_std_12", "--objective",
                                  help="the statistic that ranks the jobs: " + " | ".join(OBJECTIVES)),
    maximize: bool = typer.Option(False, "--maximize", help="the best job has the largest objective"),
    of: str = typer.Option(None, "--of", help="compare: whose statistic ranks the jobs (default: the last listed)"),
    jobs: int = typer.Option(None, "--jobs", min=1,
                             help="N jobs at once in worker processes of this machine: executor.jobs=N"),
    batch: bool = typer.Option(True, "--batch/--no-batch",
                               help="eval jobs differing only in gains: one batched evaluation (default) "
                                    "or a Hydra job each"),
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """A multirun of simulate, eval or compare over the sweep overrides (controller.lam=1,5,10): an
    MLflow parent with a child per job, the jobs ranked by the objective, the best one named [OVERRIDES]."""
    if command not in SWEEP_COMMANDS:
        fail(f"--command={command!r}: must be one of {', '.join(SWEEP_COMMANDS)}", debug, BadInput(command),
             as_json=as_json, command="sweep")
    try:
        ranking = Objective(objective, maximize, of)
    except ValueError as exc:
        fail(str(exc), debug, exc, as_json=as_json, command="sweep")
    resumed = next((a for a in ctx.args if a.lstrip("+").startswith("resume=")), None)
    if resumed is not None:  # (each job would reopen the one run: a chunked eval resumes alone)
        fail(f"{resumed}: resume is eval's (auvctl eval --resume RUN_ID); a sweep's jobs do not resume", debug,
             BadInput(resumed), as_json=as_json, command="sweep")
    options = {"executor.jobs": jobs} if jobs else {}
    execute(command, ctx.args, options, True, as_json, debug, ranking, batch, lifetime=ctx.obj)


@app.command(context_settings=RUN_SETTINGS)
def tune(
    ctx: typer.Context,
    controller: str = typer.Option(None, "--controller", help="controller=<name>: smc | iismc; default: iismc"),
    trials: int = typer.Option(None, "--trials", help="n_trials=<n>: trials this command adds to the study; "
                                "default: 50"),
    study: str = typer.Option(None, "--study", help="tune.study=<name>: the study to create or resume"),
    workers: int = typer.Option(None, "--workers", help="tune.workers=<n>: trial processes at once (with "
                                "tune.storage=journal:///runs/optuna.journal or a database URL)"),
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """Optuna searches the controller's gains (Table 3's ranges) on the evaluation scenario; each
    trial a child run, the best gains written as controller=tuned_<study> (conf/tune.yaml) [OVERRIDES]."""
    execute("tune", ctx.args, {"controller": controller, "n_trials": trials, "tune.study": study,
                               "tune.workers": workers}, False, as_json, debug, lifetime=ctx.obj)


SAVE = typer.Option(None, "--save", metavar="TRIAL", help="front.save=[N,...]: write completed trial N as "
                    "controller=front_<study>_<N> (repeatable; adds no trials unless --trials is given)")


@app.command(context_settings=RUN_SETTINGS)
def front(
    ctx: typer.Context,
    controller: str = typer.Option(None, "--controller", help="controller=<name>: the law searched, iismc | smc; "
                                "default: iismc"),
    trials: int = typer.Option(None, "--trials", help="n_trials=<n>: trials this command adds (default 200; "
                                                       "0 with --save)"),
    study: str = typer.Option(None, "--study", help="front.study=<name>: the study to create or resume"),
    objectives: str = typer.Option(None, "--objectives", help="front.objectives=[A,B]: two of pose_rms, "
                                                               "mean_std_12, chattering, effort_net, peak_thrust, "
                                                               "max_du, sum_du2 (A,B)"),
    save: list[int] = SAVE,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """The constant-gain front: Optuna's NSGA-II searches the law's constant gains (a box wider than
    Table 3) for two objectives at once (default pose_rms vs chattering), a generation of trials x
    eval.seeds in one batched engine call; SMC and IISMC at Table 3's gains and DIISMC (shipped
    policy, and policy=<another>) are placed on it. One MLflow run: tables/front, tables/references,
    figures/pareto_front.png. The same --study resumes. Save a front point with `auvctl front --study
    NAME --save N` plus the search's overrides (the report prints the command), then use it anywhere
    as controller=front_<study>_<N> (conf/front.yaml) [OVERRIDES]."""
    options = {"controller": controller, "n_trials": trials, "front.study": study,
               "front.objectives": f"[{objectives}]" if objectives else None,
               "front.save": f"[{','.join(str(n) for n in save)}]" if save else None}
    execute("front", ctx.args, options, False, as_json, debug, lifetime=ctx.obj)


@app.command(context_settings=RUN_SETTINGS)
def robustness(
    ctx: typer.Context,
    seeds: int = typer.Option(None, "--seeds", help="eval.seeds=<n>: seeds per cell; default: 10"),
    metric: str = typer.Option(None, "--metric", help="robustness.metric=<name>: " + " | ".join(OBJECTIVES)
                                + "; default: mean_std_12"),
    multirun: bool = MULTIRUN,
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """SMC, IISMC and DIISMC x compensation (feedforward, none, observer) x sensor noise x model
    mismatch x thruster saturation over N seeds: a report table and figures (conf/robustness.yaml) [OVERRIDES]."""
    execute("robustness", ctx.args, {"eval.seeds": seeds, "robustness.metric": metric}, multirun, as_json, debug,
            lifetime=ctx.obj)


@app.command(context_settings=RUN_SETTINGS)
def train(
    ctx: typer.Context,
    resume: str = typer.Option(None, "--resume", help="Continue training run RUN_ID from its last checkpoint."),
    episodes: int = typer.Option(None, "--episodes", help="trainer.episodes=<n>: the run's total, default "
                                                            "200 (with --resume: train until the run has n "
                                                            "episodes, not n more)"),
    seed: int = typer.Option(None, "--seed", help="seed=<n>: the run's seed (networks, noise, episodes); default: 0"),
    trainer: str = typer.Option(None, "--trainer", help="trainer=<name>: ddpg | td3; default: ddpg"),
    seeds: int = typer.Option(None, "--seeds", min=1,
                              help="N training seeds 0..N-1 as a multirun, in parallel on all cores: one parent "
                                   "run with every seed's evaluation and their mean and spread"),
    as_json: bool = JSON,
    debug: bool = DEBUG,
) -> None:
    """Train the DDPG gain tuner of DIISMC (conf/train.yaml); the policy is an artifact of the run [OVERRIDES]."""
    resume = resume or next((a.partition("=")[2] for a in ctx.args if a.startswith("resume=")), None)
    if resume:
        from auvctl.app.jobs.train import RESUME_OVERRIDES

        extra = [a for a in ctx.args if not a.startswith("-") and not a.startswith(RESUME_OVERRIDES)]
        if extra or seed is not None or trainer is not None:
            shown = " ".join(extra) or ("--seed" if seed is not None else "--trainer")
            fail(f"{shown}: --resume continues the run with its own config; only --episodes "
                  "(trainer.episodes) and mlflow.* may change", debug, BadInput(shown), as_json=as_json,
                 command="train")
    options = {"resume": resume if "resume=" not in " ".join(ctx.args) else None, "trainer.episodes": episodes,
               "seed": seed, "trainer": trainer}
    multirun = False
    if seeds is not None:
        if resume or seed is not None or any(a.startswith("seed=") for a in ctx.args):
            fail(f"--seeds={seeds}: trains seeds 0..{seeds - 1}; it does not go with --resume, --seed or seed=",
                  debug, BadInput("--seeds"), as_json=as_json, command="train")
        options["seed"] = ",".join(str(s) for s in range(seeds))
        if seeds > 1 and not any(a.lstrip("+").startswith(("executor=", "executor.")) for a in ctx.args):
            # one process per seed, torch on one thread each: the cores are the parallelism
            options["executor.jobs"] = min(seeds, os.cpu_count() or 1)
        multirun = True
    execute("train", ctx.args, options, multirun, as_json, debug,
            lifetime=ctx.obj)


@config_app.command("show", context_settings=RUN_SETTINGS)
def config_show(
    ctx: typer.Context,
    command: str = typer.Option("simulate", "--command",
                                help="whose primary config: simulate | eval | compare | train | tune | front | "
                                     "robustness"),
    debug: bool = DEBUG,
) -> None:
    """Print the composed, resolved config [OVERRIDES]."""
    try:
        overrides, _ = merge_options(ctx.args, {})
        overrides = with_local_configs(overrides)
        if command not in COMMANDS:
            raise BadInput(f"--command={command!r}: must be one of {', '.join(COMMANDS)}")
        from auvctl.app.names import check_names

        check_names(command, overrides)
        from omegaconf import OmegaConf

        from auvctl.app.checks import check_jobs

        check_jobs(command, [overrides])
        from auvctl.compose import compose_raw

        typer.echo(OmegaConf.to_yaml(compose_raw(command, overrides), resolve=True), nl=False)
    except BadInput as exc:
        fail(str(exc), debug, exc)


@app.command()
def ui(
    port: int = typer.Option(5000, "--port", help="Port of the MLflow UI."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to listen on (local only by default)."),
    tracking_uri: str = typer.Option(None, "--tracking-uri", help="Store to show (default: the local store)."),
    experiment: str = typer.Option("auvctl", "--experiment", help="The experiment whose runs the UI opens on."),
    open_browser: bool = typer.Option(True, "--open/--no-open", help="Open the runs in a browser, if there is one."),
) -> None:
    """The MLflow UI on the local store (runs/mlflow.db), opened on the auvctl experiment's runs."""
    from auvctl.app.browse import serve_ui

    if not 1 <= port <= 65535:
        fail(f"--port={port}: must be a TCP port in 1-65535", False, BadInput(str(port)))
    raise typer.Exit(serve_ui(host, port, tracking_uri, experiment, open_browser))


@app.command()
def report(
    run_id: str = typer.Argument(None, help="A compare's run id (default: the latest compare in the store)."),
    out: str = typer.Option(None, "--out", help="Where to write the HTML (default: runs/reports/<run id>.html)."),
    force: bool = typer.Option(False, "--force", help="Let --out replace an auvctl report that is there (nothing "
                               "else is ever replaced)."),
    log: bool = typer.Option(True, "--log/--no-log", help="Also log it as report.html of the run."),
    tracking_uri: str = typer.Option(None, "--tracking-uri", help="Store to read (default: the local store)."),
    experiment: str = typer.Option("auvctl", "--experiment", help="Where to look for the latest compare."),
    debug: bool = DEBUG,
) -> None:
    """A compare's reproduction report: ours beside the paper's Table 4, the absolute figures, the
    departures and the figures, in one self-contained HTML file (opens without network access)."""
    from auvctl.app.reproduction import NotACompare, check_out, write_report
    from auvctl.tracking import TrackingError

    try:
        check_out(out, force)
    except BadInput as exc:
        fail(str(exc), debug, exc)
    try:
        path, run = write_report(run_id, tracking_uri, experiment, out, log)
    except (TrackingError, LookupError, NotACompare) as exc:
        where = "" if isinstance(exc, (LookupError, NotACompare)) or tracking_uri is None else "--tracking-uri: "
        fail(f"{where}{exc}", debug, exc)
    except OSError as exc:
        fail(f"--out={out or 'runs/reports'}: cannot write the report: {exc.strerror or exc}", debug, exc)
    except Exception as exc:  # noqa: BLE001 - the store's own (MLflow, SQLAlchemy): one line unless --debug
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        fail(f"--tracking-uri={tracking_uri or 'the local store'}: cannot read it ({type(exc).__name__}: {first})",
             debug, exc)
    logged = f"; logged as report.html of run {run.run_id}" if log else ""
    typer.echo(f"report of compare run {run.run_id} ({run.name}): {path}{logged}")


def main() -> None:
    lifetime = Lifetime()
    try:
        _run_app(lifetime)
    except SystemExit as exc:
        if not lifetime.ran or lifetime.used_workers:
            raise
        # After a run command everything is written, closed and terminated; skip the
        # interpreter's teardown of mlflow, pandas, numba and friends (~1 s).
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (BrokenPipeError, ValueError):  # `auvctl ... | head`: the reader left
                pass
        os._exit(code)


def _run_app(lifetime: Lifetime) -> None:
    """The app as a console command, its usage errors one line (click's are three: the usage, a
    hint, the error) naming the option, the value and the rule, exit 2."""
    try:
        code = app(prog_name="auvctl", obj=lifetime, standalone_mode=False)
    except typer.Abort:
        typer.echo("Aborted!", err=True)
        raise SystemExit(1) from None
    except _click_errors() as exc:  # a usage error (exit 2) carries its command
        ctx = getattr(exc, "ctx", None)
        hint = f" (see {ctx.command_path} --help)" if ctx is not None else ""
        typer.echo(f"error: {_named(exc)}{hint}", err=True)
        raise SystemExit(exc.exit_code) from None
    raise SystemExit(code if isinstance(code, int) else 0)


def _named(exc: Exception) -> str:
    """A bad option's message as ``--seed='1e30': <the rule>`` (click's names no value)."""
    param, message = getattr(exc, "param", None), getattr(exc, "message", None)
    opts = list(getattr(param, "opts", None) or [])
    argv = sys.argv[1:]
    for i, token in enumerate(argv):
        for opt in opts:
            if token == opt and i + 1 < len(argv):
                return f"{opt}={argv[i + 1]!r}: {message}"
            if token.startswith(f"{opt}="):
                return f"{opt}={token.partition('=')[2]!r}: {message}"
    return exc.format_message()


def _click_errors() -> tuple[type[BaseException], ...]:
    """What a usage error is: Typer >= 0.2x vendors click (its errors are TyperExceptions), an
    older one raises click's own."""
    bases: list[type[BaseException]] = []
    try:
        from typer.exceptions import TyperException

        bases.append(TyperException)
    except ImportError:
        pass
    try:
        import click

        bases.append(click.ClickException)
    except ImportError:
        pass
    return tuple(bases)


if __name__ == "__main__":
    main()
