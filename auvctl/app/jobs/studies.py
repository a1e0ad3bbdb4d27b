"""Where Optuna studies live (tune's and front's): a database URL or a journal file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

SQLITE_BUSY_S = 600.0  # how long a sqlite study waits for another writer to let go of the file
JOURNAL = "journal:///"  # journal:///runs/tune.journal: Optuna's journal file, ~10x faster writes than sqlite


def local_file(url: str) -> Path | None:
    """The file of a local storage (sqlite or journal); None for a database server."""
    for prefix in ("sqlite:///", JOURNAL):
        if url.startswith(prefix):
            return Path(url.removeprefix(prefix))
    return None


def open_storage(url: str) -> Any:
    """Optuna's storage at ``url``: a database (RDB URL) or a journal file (journal:///path);
    a local file's folder is created first."""
    import optuna

    local = local_file(url)
    if local is not None:
        local.parent.mkdir(parents=True, exist_ok=True)
    if url.startswith(JOURNAL):
        from optuna.storages.journal import JournalFileBackend

        return optuna.storages.JournalStorage(JournalFileBackend(str(local)))
    if local is None:
        return optuna.storages.RDBStorage(url)
    # Optuna creates a new database's tables and stamps its alembic version unlocked: two processes
    # opening a fresh file together failed ("table studies already exists", 6 of 8 tries with 6).
    # The file lock makes one create it and the others find it made. sqlite's busy wait is long
    # (5 s by default): a writer that holds the file is waited for, not timed out on a slow machine.
    import fcntl

    with open(local.parent / f".{local.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            return optuna.storages.RDBStorage(url, engine_kwargs={"connect_args": {"timeout": SQLITE_BUSY_S}})
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def load_stored_study(key: str, url: str, name: str) -> Any | None:
    """The study ``name`` stored at ``url``, or None (no store yet, or no such study). A URL no
    storage opens, or a local store that could not be created, is a ConfigError naming ``key``
    (tune.storage, front.storage: one check for both). Creates nothing."""
    import optuna

    from auvctl.app.checks import unwritable
    from auvctl.errors import ConfigError

    local = local_file(url)
    if local is not None and not local.is_file():
        if (why := unwritable(local.parent)) is not None:
            raise ConfigError(key, url, f"cannot be created: {why}")
        return None
    optuna.logging.set_verbosity(max(optuna.logging.get_verbosity(), optuna.logging.WARNING))  # (tune's ERROR kept)
    try:
        return optuna.load_study(study_name=name, storage=open_storage(url))
    except KeyError:
        return None
    except Exception as exc:  # noqa: BLE001 - sqlalchemy's and optuna's own: a URL nothing can open
        first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        if isinstance(exc, ImportError) and url.startswith("postgresql"):  # (SQLAlchemy 2.1's is psycopg 3)
            first += " pip install 'auvctl[postgres]'"
        raise ConfigError(key, url, f"cannot be opened as an Optuna storage ({type(exc).__name__}: {first})") from None
