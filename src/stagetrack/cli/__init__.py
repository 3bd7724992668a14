"""stagetrack: which assembly step a worker is at. Reproduce the paper, run benchmarks, inspect data, train models."""

from __future__ import annotations

from importlib import metadata
from typing import Annotated

import typer

from stagetrack.cli.bench import bench_app, reproduce
from stagetrack.cli.common import OneLineErrors
from stagetrack.cli.data import data_app, tasks_app
from stagetrack.cli.har import har_app
from stagetrack.cli.live import replay, serve, state
from stagetrack.cli.train import train

app = typer.Typer(cls=OneLineErrors, no_args_is_help=True, pretty_exceptions_enable=False, help=__doc__)


def print_version(wanted: bool) -> None:
    """Typer callback of ``--version``: print ``stagetrack <version>`` and stop."""
    if wanted:
        print(f"stagetrack {metadata.version('stagetrack')}")
        raise typer.Exit()


@app.callback(help=__doc__)
def main(
    version: Annotated[
        bool, typer.Option("--version", help="print the version and exit", callback=print_version, is_eager=True)
    ] = False,
) -> None:
    """The command group (its help is the module's)."""


app.add_typer(bench_app, name="bench")
app.add_typer(data_app, name="data")
app.add_typer(tasks_app, name="tasks")
app.add_typer(har_app, name="har")
app.command()(reproduce)
app.command()(train)
for live_command in (serve, replay, state):
    app.command()(live_command)
