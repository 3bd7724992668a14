"""stagetrack: which assembly step a worker is at. Reproduce the paper, run benchmarks, inspect data, train models."""

from __future__ import annotations

import functools
import shlex
import sys
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.console import Console

from stagetrack.errors import DataError

app = typer.Typer(no_args_is_help=True, pretty_exceptions_enable=False, help=__doc__)
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks in the layout of the paper's tables.")
data_app = typer.Typer(no_args_is_help=True, help="Look at a dataset folder.")
tasks_app = typer.Typer(no_args_is_help=True, help="Built-in and user-defined tasks.")
app.add_typer(bench_app, name="bench")
app.add_typer(data_app, name="data")
app.add_typer(tasks_app, name="tasks")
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


def _csv(text: Optional[str], cast=str) -> Optional[list]:
    return None if text is None else [cast(part.strip()) for part in text.split(",") if part.strip()]


def _command_line() -> str:
    return "stagetrack " + shlex.join(sys.argv[1:])


def _bench(kind: str, config_file: Optional[Path], **options) -> Path:
    from stagetrack.config import load_config
    from stagetrack.experiments import run_benchmark
    from stagetrack.run_folder import write_run

    config = load_config(config_file, kind=kind, **options)
    result = run_benchmark(config)
    folder = write_run(result, config, _command_line())
    for note in result.notes:
        console.print(f"  {note}", highlight=False)
    console.print(f"[green]wrote[/green] {folder}", highlight=False)
    print((folder / "table.md").read_text())
    return folder


@bench_app.command("noise")
@reports_data_errors
def bench_noise(
    data: DataOption = None,
    split: SplitOption = None,
    split_seeds: SplitSeedsOption = None,
    methods: MethodsOption = None,
    tasks: TasksOption = None,
    noise: Annotated[Optional[str], typer.Option("--noise", help="comma-separated noise levels")] = None,
    seeds: Annotated[Optional[int], typer.Option("--seeds", help="noise seeds per level")] = None,
    out: OutOption = None,
    config: ConfigOption = None,
    models: ModelsOption = None,
    jobs: JobsOption = None,
) -> None:
    """Every tracker on the test trials, fed the ideal input with simulated recognition noise."""
    _bench(
        "noise", config, data=data, split=split, split_seeds=split_seeds, methods=_csv(methods),
        tasks=_csv(tasks), noise=_csv(noise, float), seeds=seeds, out=out,
        models_dir=models, n_jobs=jobs,
    )


@bench_app.command("har")
@reports_data_errors
def bench_har(
    data: DataOption = None,
    predictions: Annotated[
        Optional[str], typer.Option("--predictions", help="recognizer outputs (default stgcn; hcn, i3d_rgb_dev3, ...)")
    ] = None,
    soft: Annotated[
        Optional[bool], typer.Option("--soft/--top1", help="feed probability vectors (.probs.npz) or top-1 (default)")
    ] = None,
    split: SplitOption = None,
    split_seeds: SplitSeedsOption = None,
    methods: MethodsOption = None,
    tasks: TasksOption = None,
    out: OutOption = None,
    config: ConfigOption = None,
    models: ModelsOption = None,
    jobs: JobsOption = None,
) -> None:
    """Every tracker on the test trials, fed a real recognizer's per-frame outputs."""
    _bench(
        "har", config, data=data, predictions=predictions, soft=soft, split=split, split_seeds=split_seeds,
        methods=_csv(methods), tasks=_csv(tasks), out=out,
        models_dir=models, n_jobs=jobs,
    )


@app.command()
@reports_data_errors
def reproduce(
    data: DataOption = None,
    out: Annotated[Path, typer.Option("--out", help="folder for both runs")] = Path("runs/reproduce"),
    split_seeds: SplitSeedsOption = 1,
    methods: MethodsOption = None,
    jobs: JobsOption = None,
) -> None:
    """The paper's experiments: the noise benchmark, and the HAR benchmark where outputs exist."""
    from stagetrack.datasets import open_data

    # One models folder for both runs: the networks trained for the noise run serve the HAR run.
    common = dict(data=data, split_seeds=split_seeds, methods=_csv(methods), n_jobs=jobs, models_dir=out / "models")
    _bench("noise", None, out=out / "noise", **common)
    if data is not None and "stgcn" in open_data(data).recognizer_names():
        _bench("har", None, out=out / "har-stgcn", predictions="stgcn", **common)
    else:
        console.print("no recognizer outputs in the data: HAR benchmark skipped (give --data with IKEA ASM)")


@data_app.command("inspect")
@reports_data_errors
def data_inspect(data: Annotated[Path, typer.Option("--data", help="dataset folder")]) -> None:
    """Per task: how many trials follow the script exactly, and how the others deviate."""
    from stagetrack.datasets import open_data
    from stagetrack.datasets.deviations import deviation_report, format_deviations

    folder = open_data(data)
    print(format_deviations(deviation_report(folder.trials()), folder.untracked_videos()))


@data_app.command("calibrate")
@reports_data_errors
def data_calibrate(
    data: Annotated[Path, typer.Option("--data", help="dataset folder")],
    out: Annotated[Optional[Path], typer.Option("--out", help="JSON file to write; default: print")] = None,
) -> None:
    """Measure synthetic-trial profiles (durations, deviation rates) on real trials."""
    import json

    from stagetrack.datasets import load_dataset
    from stagetrack.datasets.synthetic import calibrate
    from stagetrack.splits import trials_by_task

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
    """Validate and print a task: its actions and steps."""
    from stagetrack.task import load_task

    loaded = load_task(task)
    print(f"{loaded.name} ({loaded.title or loaded.dataset}), {loaded.fps:g} fps")
    for step in range(loaded.n_steps):
        print(f"  step {loaded.step_name(step)}")


@app.command()
@reports_data_errors
def train(
    method: Annotated[str, typer.Option("--method", help="task-lstm or action-lstm")],
    data: DataOption = None,
    split: SplitOption = None,
    seed: Annotated[int, typer.Option("--seed", help="split seed")] = 0,
    tasks: TasksOption = None,
    config: ConfigOption = None,
    out: Annotated[Path, typer.Option("--out", help="folder of saved models")] = Path("models"),
) -> None:
    """Fit a network tracker on the training trials and save checkpoint + JSON sidecar."""
    from stagetrack.config import load_config
    from stagetrack.experiments import fit_trackers, load_trials
    from stagetrack.splits import split_tasks

    settings = load_config(config, data=data, split=split, methods=[method], tasks=_csv(tasks), models_dir=out)
    trials, source = load_trials(settings)
    fit_trackers(settings, split_tasks(trials, settings.split, seed), seed)
    for path in sorted(out.rglob("*.pt")):
        console.print(f"[green]saved[/green] {path}", highlight=False)
    console.print(f"{method} trained on {source} (split {settings.split}, seed {seed})", highlight=False)
