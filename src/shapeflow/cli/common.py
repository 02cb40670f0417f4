"""Pieces shared by every command module: exit codes, clean refusals.

Exit codes: 0 success, 2 refused input (nothing written), 3 solver failure (the
partial result is written, flagged), 130/143 interrupted by SIGINT/SIGTERM.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import typer

EXIT_REFUSED = 2
EXIT_SOLVER = 3

F = TypeVar("F", bound=Callable[..., Any])


def fail(message: str, code: int = EXIT_REFUSED) -> None:
    """Print ``error: message`` to stderr and exit with ``code``."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def refuse_bad_input(command: F) -> F:
    """Turn a ParameterError or FileFormatError raised by a command into a clean refusal (exit 2)."""
    from shapeflow.io.runfile import FileFormatError
    from shapeflow.model.params import ParameterError

    @functools.wraps(command)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return command(*args, **kwargs)
        except (ParameterError, FileFormatError) as exc:
            fail(str(exc))

    return wrapper  # type: ignore[return-value]
