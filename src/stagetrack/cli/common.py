"""What every command shares: the error console, one-line errors, the common options and their defaults."""

from __future__ import annotations

import functools
import os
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

from stagetrack.config import BenchConfig, default_jobs, folder_problem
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
    if path is not None and (problem := folder_problem(path)):
        raise BadParameter(problem)
    return path


def checked_by(check: Callable[[Any], Any]) -> Callable[[Any], Any]:
    """A Typer callback: the value, if ``check`` takes it (None passes); ``check``'s DataError, as the flag's error."""

    def callback(value: Any) -> Any:
        if value is not None:
            try:
                check(value)
            except DataError as error:
                raise BadParameter(str(error)) from None
        return value

    return callback


def split_kind(value: Optional[str]) -> Optional[str]:
    """Typer callback: the value, if it names a kind of split (None passes)."""
    kinds = get_args(SplitKind)
    if value is not None and value not in kinds:
        raise BadParameter(f"must be {' or '.join(map(repr, kinds))} (got {value!r})")
    return value


DATA_HELP = "dataset folder (IKEA ASM, HA4M or a parent of both)"
RequiredDataOption = Annotated[Path, typer.Option("--data", help=DATA_HELP, callback=existing_folder)]
DataOption = Annotated[
    Optional[Path], typer.Option("--data", help=DATA_HELP, callback=existing_folder, show_default=config_default("data"))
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


SeedOption = Annotated[int, typer.Option("--seed", help="split seed", min=0)]


def out_option(default: str) -> Any:
    """The ``--out`` option of a benchmark command, whose default folder ``default`` describes."""
    return Annotated[Optional[Path], typer.Option("--out", help="run folder to write", show_default=default)]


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


def note(text: str, markup: bool = True) -> None:
    """Print a line for the user on stderr, unbroken, so that a command or path in it can be copied whole.

    ``markup=False`` for text made of names and paths, whose brackets (``hsmm[lag_s=1]``) are not styles.
    """
    console.print(text, highlight=False, soft_wrap=True, markup=markup)


def synthetic_note(trials_per_task: int, what: str = "a demo, not a result") -> None:
    """Say, before the work starts, that a command without ``--data`` runs on synthetic trials."""
    note(
        f"[bold]Synthetic trials[/bold] ({trials_per_task} per task, drawn from profiles calibrated on "
        f"the real data): {what}. Give --data DIR for the real datasets."
    )


def output_folder(path: Path, flag: str) -> Path:
    """Create ``path`` (and its parents) to write into before any work starts; a DataError naming ``flag`` if it cannot be."""
    blocker = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), None)
    if blocker == path:
        raise DataError(f"{flag}: {path} is a file; expected a folder")
    if blocker is not None:
        raise DataError(f"{flag}: cannot create folder {path}: {blocker} is a file")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise DataError(f"{flag}: cannot create folder {path}: {error.strerror}") from None
    if not os.access(path, os.W_OK):
        raise DataError(f"{flag}: folder {path} is not writable")
    return path


def output_file(path: Path, flag: str) -> Path:
    """``path``, a file to write, once its folder exists (created if need be); a DataError naming ``flag`` if it cannot be."""
    if path.is_dir():
        raise DataError(f"{flag}: {path} is a folder; expected a file name")
    output_folder(path.parent, flag)
    return path


def models_folder(config: BenchConfig, origin: Callable[[str, str], str]) -> None:
    """Create the run's models folder before its work, if a network may be saved there; ``origin`` names the setting."""
    from stagetrack.experiments import trains_network
    from stagetrack.trackers import tracker_class

    if config.models_dir is not None and any(trains_network(tracker_class(m)) for m in config.methods):
        output_folder(config.models_dir, origin("--models", "models_dir"))


def setting_origin(options: dict[str, Any], config_file: Optional[Path]) -> Callable[[str, str], str]:
    """Where a setting came from, for an error: ``origin("--out", "out")`` is the flag, or the configuration file's field."""

    def origin(flag: str, field: str) -> str:
        return flag if options.get(field) is not None or config_file is None else f"{config_file}: {field}"

    return origin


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


def check_tasks(names: Optional[list[str]], synthetic: bool, flag: str) -> None:
    """A DataError naming ``flag`` for a task name the trials cannot be of (built-in tasks; synthetic: their profiles)."""
    if not names:
        return
    from stagetrack.datasets.synthetic import builtin_profiles
    from stagetrack.task import builtin_task_names

    known = list(builtin_profiles()) if synthetic else builtin_task_names()
    # The synthetic trials of a task are also asked for by their own name (synthetic_<task>).
    unknown = [n for n in names if (real_task_name(n) if synthetic else n) not in known]
    if unknown:
        what = "task" if len(unknown) == 1 else "tasks"
        raise DataError(f"{flag}: unknown {what} {', '.join(map(repr, unknown))}; expected one of {', '.join(known)}")


def real_task_name(task: str) -> str:
    """The built-in task a synthetic task name (synthetic_<task>) stands for; a real name as it is."""
    from stagetrack.datasets.synthetic import SYNTHETIC_PREFIX

    return task.removeprefix(SYNTHETIC_PREFIX)
