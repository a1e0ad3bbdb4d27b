"""The tracking store: where runs go, reaching it, and creating it once under a lock."""

from __future__ import annotations

import base64
import contextlib
import fcntl
import json
import os
import tempfile
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from auvctl.errors import ArtifactError
from auvctl.options import TRACKING_SCHEMES as SCHEMES
from auvctl.options import redact, scheme_of
from auvctl.statistics import VIEW
from auvctl.statistics import names as statistic_names

DEFAULT_URI = "sqlite:///runs/mlflow.db"
REACH_TIMEOUT_S = 5.0
SQLITE_HEADER = b"SQLite format 3\x00"


class TrackingError(RuntimeError):
    """The tracking store cannot be used (unreachable server, unwritable path): the command's
    input, exit 2. A ``fault`` (the tracking process killed) is no input of the user's: exit 1."""

    fault = False


class TrackingFault(TrackingError):
    """The tracking machinery failed under a command whose input was sound (its process killed)."""

    fault = True


def tracking_uri(configured: str | None) -> str:
    """The URI runs go to: the config's, else $MLFLOW_TRACKING_URI, else the local sqlite store."""
    return configured or os.environ.get("MLFLOW_TRACKING_URI") or DEFAULT_URI


def check_store(uri: str) -> None:
    """Fail fast, in one line, on a store that cannot be used: an unknown scheme; a sqlite
    store that is a folder, not a sqlite database, or not writable; a server that does not
    answer (within REACH_TIMEOUT_S)."""
    scheme = scheme_of(uri)
    if scheme and scheme not in SCHEMES:
        raise TrackingError(f"tracking URI {redact(uri)!r}: the scheme must be one of {', '.join(SCHEMES)} "
                            "(mlflow.tracking_uri / MLFLOW_TRACKING_URI)")
    if scheme in ("http", "https", "postgresql", "mysql", "mssql"):
        try:
            urllib.parse.urlsplit(uri).port  # noqa: B018 - raises on a port that is not a number
        except ValueError as exc:
            raise TrackingError(f"tracking URI {redact(uri)!r}: {exc} (mlflow.tracking_uri / MLFLOW_TRACKING_URI)") \
                from None
    if scheme in ("postgresql", "mysql", "mssql"):
        _check_driver(uri)
    if scheme in ("", "file") and os.environ.get("MLFLOW_ALLOW_FILE_STORE", "").lower() not in ("true", "1"):
        # (MLflow 3 raises as it opens one, inside the job)
        raise TrackingError(f"tracking URI {redact(uri)!r}: a plain path or file:// is MLflow's file store, which "
                            "MLflow 3 refuses (MLFLOW_ALLOW_FILE_STORE=true allows it); a local store is "
                            "sqlite:///<path>.db (mlflow.tracking_uri / MLFLOW_TRACKING_URI)")
    path = _sqlite_path(uri)
    if path is not None:
        try:
            _check_sqlite_file(path)
        except OSError as exc:  # (a name past the file system's limit, a path through a file)
            shown = str(path) if len(str(path)) <= 80 else f"{str(path)[:60]}...({len(str(path))} characters)"
            raise TrackingError(f"the tracking store {shown} cannot be opened: {exc.strerror} "
                                "(mlflow.tracking_uri / MLFLOW_TRACKING_URI)") from None
    check_reachable(uri)


def _check_driver(uri: str) -> None:
    """A database store's Python driver is installed (else MLflow fails inside the job)."""
    try:
        from sqlalchemy.engine import make_url

        make_url(uri).get_dialect().import_dbapi()
    except ImportError as exc:
        raise TrackingError(f"tracking URI {redact(uri)!r}: its database driver is not installed "
                            f"({exc.name or exc}): pip install it, or use another store (mlflow.tracking_uri / "
                            "MLFLOW_TRACKING_URI)") from None
    except Exception as exc:  # noqa: BLE001 - a URL SQLAlchemy cannot read
        raise TrackingError(f"tracking URI {redact(uri)!r}: {redact(str(exc))}") from None


def _check_sqlite_file(path: Path) -> None:
    hint = "move it away or set mlflow.tracking_uri"
    if path.exists() and not path.is_file():
        raise TrackingError(f"the tracking store {path} is not a sqlite file (a folder?): {hint}")
    if path.is_file():
        try:
            with open(path, "r+b") as db:  # opened for writing, nothing written
                head = db.read(len(SQLITE_HEADER))
        except OSError as exc:
            raise TrackingError(f"the tracking store {path} cannot be written ({exc.strerror}): {hint}") from None
        if head and head != SQLITE_HEADER:
            raise TrackingError(f"the tracking store {path} is not a sqlite database: {hint}")
        if head:  # the header alone proves little: have sqlite read the schema
            import sqlite3

            try:
                with contextlib.closing(sqlite3.connect(f"file:{path.resolve()}?mode=ro", uri=True, timeout=30)) as db:
                    db.execute("PRAGMA schema_version").fetchone()
            except sqlite3.DatabaseError as exc:
                if "locked" not in str(exc):
                    raise TrackingError(f"the tracking store {path} is not a sqlite database ({exc}): "
                                        f"{hint}") from None
    if not path.parent.exists() and not Path(os.path.abspath(path)).is_relative_to(Path.cwd()):
        # (mkdir -p of an absolute path, as root, made folders at the root for a typo)
        raise TrackingError(f"the tracking store's folder {path.parent} does not exist: create it, or keep the store "
                            "inside the working folder, where auvctl creates its folders (mlflow.tracking_uri / "
                            "MLFLOW_TRACKING_URI)")
    folder = path.parent
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    try:  # sqlite writes its journal beside the store
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise TrackingError(f"the tracking store's folder {folder} cannot be written ({exc.strerror}): "
                            f"{hint}") from None


def check_reachable(uri: str) -> None:
    """Fail fast (within REACH_TIMEOUT_S) when a remote tracking server does not answer."""
    if not uri.startswith(("http://", "https://")):
        return
    parts = urllib.parse.urlsplit(uri)
    health = urllib.parse.urlunsplit(parts._replace(netloc=parts.netloc.rpartition("@")[2],
                                                    path=parts.path.rstrip("/") + "/health"))
    request = urllib.request.Request(health)
    if parts.username is not None:  # user:pass@host, as MLflow's client sends it
        token = base64.b64encode(f"{parts.username}:{parts.password or ''}".encode()).decode()
        request.add_header("Authorization", f"Basic {token}")
    try:
        with urllib.request.urlopen(request, timeout=REACH_TIMEOUT_S) as response:
            response.read(64)
    except (urllib.error.URLError, OSError, ValueError) as exc:
        reason = getattr(exc, "reason", exc)
        raise TrackingError(f"tracking server {redact(uri)} is unreachable ({reason}); "
                            "start it (`mlflow server`) or set mlflow.tracking_uri / MLFLOW_TRACKING_URI") from None


def _sqlite_path(uri: str) -> Path | None:
    return Path(uri.removeprefix("sqlite:///")) if uri.startswith("sqlite:///") else None


@contextmanager
def _store_lock(uri: str) -> Iterator[None]:
    path = _sqlite_path(uri)
    if path is None:
        yield
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.parent / ".mlflow.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def create_store(uri: str) -> None:
    """Create (or migrate) the store under its lock, for a process that opens it otherwise
    unlocked (``auvctl ui``: MLflow's server creates a missing store as it starts)."""
    import mlflow

    path = _sqlite_path(uri)
    with _store_lock(uri):
        _create_whole(path)
        # By its absolute path: MLflow caches a store per URI for the process's life, and a
        # relative one cached here would follow this process into another working folder.
        mlflow.MlflowClient(f"sqlite:///{path.resolve()}" if path else uri).search_experiments(max_results=1)


def _create_whole(path: Path | None) -> None:
    """A missing sqlite store made whole or not at all (called under its lock): created and
    migrated under a temporary name, then renamed into place. Made in place, a full disk
    mid-migration left a store at a revision whose columns were half added, which every later
    command failed to migrate ("duplicate column name")."""
    import mlflow

    if path is None or path.exists():
        return
    fresh = path.parent / f".{path.name}.new-{os.getpid()}"
    try:
        mlflow.MlflowClient(f"sqlite:///{fresh.resolve()}").search_experiments(max_results=1)
        os.replace(fresh, path)
    finally:
        for leftover in (fresh, fresh.with_name(fresh.name + "-journal")):
            leftover.unlink(missing_ok=True)


# The MLflow UI opens an experiment of this kind on its runs ("Model training"), not on the
# GenAI pages it shows an experiment of no kind.
EXPERIMENT_KIND_TAG, EXPERIMENT_KIND = "mlflow.experimentKind", "custom_model_development"

# The runs list with the headline results as columns: MLflow's UI keeps the columns a user picks
# in the browser only, but opens a "shared view" (its Share button's JSON, kept as an experiment
# tag) that a URL names; auvctl writes one with the experiment. Columns no run has are not shown.
RESULTS_VIEW_KEY = "auvctl-results"
RESULTS_VIEW_TAG = f"mlflow.sharedViewState.{RESULTS_VIEW_KEY}"
RESULT_COLUMNS = (*statistic_names(VIEW), "best.mean_std_12", "best.pose_rms",
                  "paper_headline_pct")
RESULTS_VIEW = json.dumps({"selectedColumns": [f"metrics.`{name}`" for name in RESULT_COLUMNS],
                           "orderByKey": "attributes.start_time", "orderByAsc": False})
EXPERIMENT_TAGS = {EXPERIMENT_KIND_TAG: EXPERIMENT_KIND, RESULTS_VIEW_TAG: RESULTS_VIEW}


def runs_page(experiment_id: str) -> str:
    """The UI's address (after its host) of the experiment's runs in model-training mode (the
    sidebar's mode is the browser's, GenAI unless the URL says), in the results view."""
    return f"#/experiments/{experiment_id}/runs?workflowType=machine_learning&viewStateShareKey={RESULTS_VIEW_KEY}"


def experiment_id_in(uri: str, experiment: str) -> str | None:
    """The id of the active experiment named so in a local sqlite store, read without MLflow
    (for `auvctl ui`'s URL); None for another store, or none of that name. An experiment made
    before auvctl tagged its kind and its results view is tagged now (MLflow's client, only then)."""
    import sqlite3

    path = _sqlite_path(uri)
    if path is None or not path.is_file():
        return None
    try:
        with sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=5) as db:
            row = db.execute("SELECT experiment_id FROM experiments WHERE name = ? AND lifecycle_stage = 'active'",
                             (experiment,)).fetchone()
            tags = {} if row is None else dict(db.execute(
                "SELECT key, value FROM experiment_tags WHERE experiment_id = ?", (row[0],)).fetchall())
    except sqlite3.Error:
        return None
    if row is None:
        return None
    missing = _missing_tags(tags)
    if missing:
        import mlflow

        client = mlflow.MlflowClient(f"sqlite:///{path.resolve()}")
        try:
            for key, value in missing.items():
                client.set_experiment_tag(str(row[0]), key, value)
        except Exception:  # (a read-only store: the UI still shows it, in MLflow's default view)
            pass
    return str(row[0])


def _missing_tags(tags: dict[str, str]) -> dict[str, str]:
    """auvctl's experiment tags that ``tags`` lacks or holds stale (a results view of an older
    auvctl)."""
    return {key: value for key, value in EXPERIMENT_TAGS.items() if tags.get(key) != value}


def prepare_store(uri: str, experiment: str, artifact_root: str) -> str:
    """Create the store and the experiment once, safely; returns the experiment id."""
    import mlflow

    check_reachable(uri)
    with _store_lock(uri):
        _create_whole(_sqlite_path(uri))
        mlflow.set_tracking_uri(uri)
        client = mlflow.MlflowClient(uri)
        found = client.get_experiment_by_name(experiment)
        if found is not None:
            for key, value in _missing_tags(found.tags).items():  # (made before auvctl set them)
                client.set_experiment_tag(found.experiment_id, key, value)
            return found.experiment_id
        location = Path(artifact_root).resolve().as_uri() if _sqlite_path(uri) is not None else None
        return client.create_experiment(experiment, artifact_location=location, tags=dict(EXPERIMENT_TAGS))


def fetch_artifacts(uri: str, store: str) -> str:
    import mlflow
    from mlflow.exceptions import MlflowException

    # MLflow's download bar is noise before a one-line answer (and in a log file).
    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    path = _sqlite_path(store)
    if path is not None and not path.is_file():  # opening it would create an empty store
        raise ArtifactError(f"cannot fetch {uri}: there is no store at {path} (nothing was tracked there yet)")
    try:
        # Under the store's lock: opening a store that another command is creating (or
        # migrating) at that moment would run MLflow's migrations twice and corrupt it.
        with _store_lock(store):  # an absolute URI: see create_store
            absolute = f"sqlite:///{path.resolve()}" if path is not None else store
            return mlflow.artifacts.download_artifacts(artifact_uri=uri, tracking_uri=absolute)
    except (MlflowException, OSError) as exc:
        raise ArtifactError(f"cannot fetch {uri} from {redact(store)}: {str(exc).splitlines()[0]}") from None


def end_orphans(uri: str) -> list[str]:
    """End as KILLED the store's RUNNING runs whose owner process is gone; their ids. (A store
    not created yet has none: it is not created here.)"""
    import mlflow

    from auvctl.tracking.owner import end_orphaned_runs

    check_reachable(uri)
    path = _sqlite_path(uri)
    if path is not None and not path.is_file():
        return []
    with _store_lock(uri):  # opening a store mid-creation would migrate it twice
        client = mlflow.MlflowClient(f"sqlite:///{path.resolve()}" if path is not None else uri)
        experiments = [e.experiment_id for e in client.search_experiments()]
        return end_orphaned_runs(client, experiments)


UNFINISHED_REASON = ("its job's process ended without ending it (killed, or lost with its machine) before the "
                     "multirun's launcher returned")


def job_runs(uri: str, parent_run_id: str) -> list[tuple[str, str | None, str]]:
    """A multirun parent's children, newest first: (run id, its ``job`` tag or None, status)."""
    import mlflow

    path = _sqlite_path(uri)
    client = mlflow.MlflowClient(f"sqlite:///{path.resolve()}" if path is not None else uri)
    experiment = client.get_run(parent_run_id).info.experiment_id
    runs = client.search_runs([experiment], filter_string=f"tags.mlflow.parentRunId = '{parent_run_id}'",
                              max_results=10000, order_by=["attributes.start_time DESC"])
    return [(run.info.run_id, run.data.tags.get("job"), run.info.status) for run in runs]


def end_unfinished_children(uri: str, parent_run_id: str) -> list[str]:
    """End as KILLED, with UNFINISHED_REASON, the runs under a multirun's parent still RUNNING
    once its launcher has returned: every job has returned by then, so a run still open is one a
    dead job process left (a Ray worker killed mid-job, whose job Ray then ran again). Their ids."""
    import mlflow
    from mlflow.entities import RunTag

    path = _sqlite_path(uri)
    with _store_lock(uri):
        client = mlflow.MlflowClient(f"sqlite:///{path.resolve()}" if path is not None else uri)
        experiment = client.get_run(parent_run_id).info.experiment_id
        ended, parents = [], [parent_run_id]
        while parents:  # (and their own children: a compare job's per-law runs)
            query = f"attributes.status = 'RUNNING' and tags.mlflow.parentRunId = '{parents.pop()}'"
            for run in client.search_runs([experiment], filter_string=query, max_results=1000):
                tags = [RunTag("status", "killed"), RunTag("reason", UNFINISHED_REASON)]
                client.log_batch(run.info.run_id, tags=tags)
                client.set_terminated(run.info.run_id, status="KILLED")
                ended.append(run.info.run_id)
                parents.append(run.info.run_id)
        return ended
