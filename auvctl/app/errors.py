"""How the application reports bad input: one line naming the key, the value and the rule, exit 2."""

from __future__ import annotations

import traceback

import typer

from auvctl.options import redact_text

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class BadInput(Exception):
    """Invalid command-line input: reported in one line with exit status 2."""


def fail(message: str, debug: bool, exc: BaseException) -> None:
    if debug:
        traceback.print_exception(exc)
    typer.echo(f"error: {redact_text(message)}", err=True)
    raise typer.Exit(EXIT_BAD_INPUT)
