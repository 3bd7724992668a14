"""What every command shares: the error console, one-line errors, the common options and their defaults."""

from __future__ import annotations

import functools
import re
import shlex
import sys
from pathlib import Path
from typing import Annotated, Any, Callable, Optional, get_args

import typer
from rich.console import Console
from rich.text import Text
from typer._click.exceptions import BadParameter, NoArgsIsHelpError, UsageError
from typer.core import TyperGroup

from stagetrack.config import BenchConfig, default_jobs
from stagetrack.errors import DataError
from stagetrack.splits import SplitKind
from stagetrack.trackers import TRACKERS

console = Console(stderr=True)


def config_default(field: str) -> str:
    """How the default of a :class:`~stagetrack.config.BenchConfig` field reads in ``--help``."""
    info = BenchConfig.model_fields[field]
    value = info.get_default(call_default_factory=True)
    if isinstance(value, list):
        return ",".join(str(v) for v in value)
    return "synthetic trials" if field == "data" else str(value)


def existing_folder(path: Optional[Path]) -> Optional[Path]:
    """Typer callback: the path, if it is an existing folder (None passes)."""
    if path is not None and not path.is_dir():
        raise BadParameter(f"folder {path} does not exist" if not path.exists() else f"{path} is not a folder")
    return path


def split_kind(value: Optional[str]) -> Optional[str]:
    """Typer callback: the value, if it names a kind of split (None passes)."""
    kinds = get_args(SplitKind)
    if value is not None and value not in kinds:
        raise BadParameter(f"must be {' or '.join(map(repr, kinds))} (got {value!r})")
    return value


RequiredDataOption = Annotated[
    Path, typer.Option("--data", help="dataset folder (IKEA ASM, HA4M or a parent of both)", callback=existing_folder)
]
DataOption = Annotated[
    Optional[Path],
    typer.Option(
        "--data", help="dataset folder (IKEA ASM, HA4M or a parent of both)", callback=existing_folder,
        show_default=config_default("data"),
    ),
]
SplitOption = Annotated[
    Optional[str],
    typer.Option(
        "--split", help="random (70:10:20 per task) or file (the dataset's own)", callback=split_kind,
        show_default=config_default("split"),
    ),
]
SplitSeedsOption = Annotated[
    Optional[int],
    typer.Option("--split-seeds", help="repeat the random split with seeds 0..N-1", show_default=config_default("split_seeds")),
]
MethodsOption = Annotated[
    Optional[str],
    typer.Option("--methods", help=f"comma-separated, of {', '.join(TRACKERS)}", show_default="all installed"),
]
TasksOption = Annotated[Optional[str], typer.Option("--tasks", help="comma-separated task names", show_default="all")]
OutOption = Annotated[
    Optional[Path],
    typer.Option("--out", help="run folder to write", show_default="runs/noise, runs/har-<recognizer>; runs/synthetic-noise"),
]
ConfigOption = Annotated[
    Optional[Path], typer.Option("--config", help="YAML file of benchmark options (the command line wins)", show_default="none")
]
ModelsOption = Annotated[
    Optional[Path],
    typer.Option(
        "--models", help="folder of saved networks: load the ones trained on the same data with the same "
        "parameters, train and save the others", show_default=config_default("models_dir"),
    ),
]
JobsOption = Annotated[
    Optional[int],
    typer.Option("--jobs", help="parallel worker processes (≥ 1)", show_default=f"all cores ({default_jobs()} here)"),
]


class OneLineErrors(TyperGroup):
    """The root command group: a bad option value ends with one line naming the flag, and exit status 2."""

    def invoke(self, ctx: Any) -> Any:
        """Run the command; a usage error becomes ``error: --flag: problem``."""
        try:
            return super().invoke(ctx)
        except NoArgsIsHelpError:
            raise
        except UsageError as error:
            _fail(_one_line(error))


def _one_line(error: UsageError) -> str:
    if isinstance(error, BadParameter) and error.param is not None and type(error) is BadParameter:
        flag = "/".join(getattr(error.param, "opts", None) or [error.param.name])
        if error.message.startswith("Input should be"):
            return f"{flag} must be{error.message.removeprefix('Input should be')}"
        if error.message.startswith("must be"):
            return f"{flag} {error.message}"
        return f"{flag}: {error.message}"
    return error.format_message().replace("\n", " ")


def _fail(message: str) -> None:
    console.print(Text.assemble(("error:", "bold red"), " ", message), highlight=False, soft_wrap=True)
    raise typer.Exit(2)


def reports_data_errors(command: Callable) -> Callable:
    """Turn a DataError into one clear line and exit status 2, instead of a traceback."""

    @functools.wraps(command)
    def wrapper(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except DataError as error:
            _fail(str(error))

    return wrapper


def csv_list(text: Optional[str], cast: Callable = str, flag: str = "") -> Optional[list]:
    """The items of a comma-separated option value, or None when the option was not given.

    Commas inside brackets belong to an item: ``hsmm,hsmm[lag_s=1,skips=false]`` is two methods.
    With ``cast=float``, an item that is not a number is a :class:`DataError` naming ``flag``.
    """
    if text is None:
        return None
    items = [part.strip() for part in re.split(r",(?![^\[]*\])", text) if part.strip()]
    values = []
    for item in items:
        try:
            values.append(cast(item))
        except ValueError:
            raise DataError(f"{flag}: {item!r} is not a number") from None
    return values


def command_line() -> str:
    """The command line as typed, for the run folder."""
    return "stagetrack " + shlex.join(sys.argv[1:])
