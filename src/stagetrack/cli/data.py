"""Commands that look at data and tasks: ``data inspect``, ``data calibrate``, ``tasks list``, ``tasks show``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

from stagetrack.cli.common import RequiredDataOption, console, output_file, reports_data_errors

data_app = typer.Typer(no_args_is_help=True, help="Look at a dataset folder.")
tasks_app = typer.Typer(no_args_is_help=True, help="Built-in and user-defined tasks.")


@data_app.command("inspect")
@reports_data_errors
def data_inspect(data: RequiredDataOption) -> None:
    """Per task: how many trials follow the script exactly, and how the others deviate."""
    from stagetrack.datasets import open_data
    from stagetrack.datasets.deviations import deviation_report, format_deviations

    folder = open_data(data)
    print(format_deviations(deviation_report(folder.trials()), folder.untracked_videos()))


@data_app.command("calibrate")
@reports_data_errors
def data_calibrate(
    data: RequiredDataOption,
    out: Annotated[Optional[Path], typer.Option("--out", help="JSON file to write", show_default="print it")] = None,
) -> None:
    """Measure synthetic-trial profiles (durations, deviation rates) on real trials."""
    import json

    from stagetrack.datasets import load_dataset
    from stagetrack.datasets.synthetic import calibrate
    from stagetrack.splits import trials_by_task

    if out is not None:
        output_file(out, "--out")
    groups = trials_by_task(load_dataset(data))
    profiles = {name: calibrate(ts[0].task, ts).model_dump() for name, ts in groups.items()}
    text = json.dumps(profiles, indent=2) + "\n"
    if out is None:
        print(text)
    else:
        out.write_text(text)
        console.print(f"[green]wrote[/green] {out}")


@tasks_app.command("list")
def tasks_list() -> None:
    """The built-in tasks."""
    from stagetrack.task import builtin_tasks

    for task in builtin_tasks():
        print(f"{task.name:20s} {task.dataset:9s} {task.n_steps:3d} steps  {task.title}")


@tasks_app.command("show")
@reports_data_errors
def tasks_show(task: Annotated[str, typer.Argument(help="built-in name or a .yaml/.json task file")]) -> None:
    """Validate and print a task: its actions (index, class id, name) and steps."""
    from stagetrack.task import load_task

    loaded = load_task(task)
    print(f"{loaded.name} ({loaded.title or loaded.dataset}), {loaded.fps:g} fps")
    for index, (class_id, name) in enumerate(loaded.actions.items()):
        print(f"  action {index} (class {class_id}): {name}")
    for step in range(loaded.n_steps):
        print(f"  step {loaded.step_name(step)}")
