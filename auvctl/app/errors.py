"""How the application reports bad input: one line naming the key, the value and the rule, exit 2."""

from __future__ import annotations

import json
import traceback

import typer

from auvctl.options import redact_text

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class BadInput(Exception):
    """Invalid command-line input: reported in one line with exit status 2."""


def fail(message: str, debug: bool, exc: BaseException, *, as_json: bool = False, command: str | None = None) -> None:
    """The one line on stderr, exit 2; with ``--json`` stdout gets its JSON object too (a
    ``... --json | jq`` reads a refusal as it reads a result)."""
    if debug:
        traceback.print_exception(exc)
    message = redact_text(message)
    typer.echo(f"error: {message}", err=True)
    if as_json:
        answer_in_json(command, "refused", message)
    raise typer.Exit(EXIT_BAD_INPUT)


def answer_in_json(command: str | None, status: str, reason: str) -> None:
    """The JSON object of a command that ran nothing to its report: refused, interrupted, failed."""
    typer.echo(json.dumps({"command": command, "status": status, "reason": reason, "run_ids": []}, indent=1))
