"""What every command shares: the error console, the one-line error handler, the common options."""

from __future__ import annotations

import functools
import re
import shlex
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from stagetrack.errors import DataError

console = Console(stderr=True)

DataOption = Annotated[
    Optional[Path], typer.Option("--data", help="dataset folder (IKEA ASM, HA4M or a parent of both); default: synthetic")
]
SplitOption = Annotated[
    Optional[str], typer.Option("--split", help="random (70:10:20 per task, the default) or file (the dataset's own)")
]
SplitSeedsOption = Annotated[Optional[int], typer.Option("--split-seeds", help="repeat the random split with seeds 0..N-1")]
MethodsOption = Annotated[Optional[str], typer.Option("--methods", help="comma-separated methods; default: all")]
TasksOption = Annotated[Optional[str], typer.Option("--tasks", help="comma-separated task names; default: all")]
OutOption = Annotated[Optional[Path], typer.Option("--out", help="run folder to write")]
ConfigOption = Annotated[Optional[Path], typer.Option("--config", help="YAML file of benchmark options")]
ModelsOption = Annotated[Optional[Path], typer.Option("--models", help="folder of saved models: load, or train and save")]
JobsOption = Annotated[Optional[int], typer.Option("--jobs", help="parallel worker processes (default -1: all cores)")]


def reports_data_errors(command):
    """Turn a DataError into one clear line and exit status 2, instead of a traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except DataError as error:
            console.print(f"[bold red]error:[/bold red] {error}", highlight=False, soft_wrap=True)
            raise typer.Exit(2) from error

    return wrapper


def csv_list(text: Optional[str], cast=str) -> Optional[list]:
    """The items of a comma-separated option value, or None when the option was not given.

    Commas inside brackets belong to an item: ``hsmm,hsmm[lag_s=1,skips=false]`` is two methods.
    """
    if text is None:
        return None
    return [cast(part.strip()) for part in re.split(r",(?![^\[]*\])", text) if part.strip()]


def command_line() -> str:
    """The command line as typed, for the run folder."""
    return "stagetrack " + shlex.join(sys.argv[1:])
