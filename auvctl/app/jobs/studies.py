"""Where Optuna studies live (tune's and front's): a database URL or a journal file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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
    return optuna.storages.RDBStorage(url)
