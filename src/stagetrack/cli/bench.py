"""Benchmark commands: ``bench noise``, ``bench har`` and ``reproduce``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Optional

import typer
from rich.markup import escape

from stagetrack.cli.common import (
    ConfigOption,
    DataOption,
    JobsOption,
    MethodsOption,
    ModelsOption,
    SplitOption,
    SplitSeedsOption,
    TasksOption,
    check_tasks,
    command_line,
    config_default,
    console,
    csv_list,
    existing_folder,
    models_folder,
    note,
    synthetic_note,
    out_option,
    output_folder,
    reports_data_errors,
    setting_origin,
)
from stagetrack.config import REAL_SEEDS, SYNTHETIC_SEEDS
from stagetrack.errors import DataError

if TYPE_CHECKING:
    from stagetrack.datasets import DataFolder

SchedulerOption = Annotated[
    Optional[str],
    typer.Option("--scheduler", help="score on the Dask scheduler at ADDRESS (e.g. tcp://host:8786)", show_default="local processes"),
]
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks in the layout of the paper's tables.")
HarDataOption = Annotated[
    Optional[Path],
    typer.Option(
        "--data", help="dataset folder with recognizer outputs (IKEA ASM, HA4M or a parent of both); required here "
        "or as data: in --config", callback=existing_folder, show_default="none",
    ),
]


def _bench(kind: str, config_file: Optional[Path], data_folder: "DataFolder | None" = None, **options) -> Path:
    """Run one benchmark from the command line's options and write its run folder; ``data_folder``: the data, already opened."""
    from stagetrack.config import load_config
    from stagetrack.experiments import run_benchmark
    from stagetrack.progress import Progress
    from stagetrack.run_folder import RunStart, write_run

    started = RunStart.now()
    config = load_config(config_file, kind=kind, **options)
    if kind == "har" and config.data is None:
        raise DataError("bench har needs --data DIR (or data: in --config), a dataset folder with recognizer outputs")
    origin = setting_origin(options, config_file)
    check_tasks(config.tasks, config.data is None, origin("--tasks", "tasks"))
    output_folder(config.out, origin("--out", "out"))
    models_folder(config, origin)
    if config.data is None and kind == "noise":
        synthetic_note(config.synthetic_trials)
    result = run_benchmark(config, folder=data_folder)
    with Progress(console) as progress:
        folder = write_run(result, config, command_line(), started, progress)
    for line in result.notes:
        note(f"  {line}", markup=False)
    note(f"[green]wrote[/green] {escape(str(folder))}")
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
    noise: Annotated[
        Optional[str], typer.Option("--noise", help="comma-separated noise levels in [0, 1]", show_default=config_default("noise"))
    ] = None,
    seeds: Annotated[
        Optional[int],
        typer.Option("--seeds", help="noise seeds per level", show_default=f"{REAL_SEEDS}; {SYNTHETIC_SEEDS} on synthetic trials"),
    ] = None,
    out: out_option("runs/noise; runs/synthetic-noise without --data") = None,
    config: ConfigOption = None,
    models: ModelsOption = None,
    jobs: JobsOption = None,
    scheduler: SchedulerOption = None,
) -> None:
    """Every tracker on the test trials, fed the ideal input with simulated recognition noise."""
    _bench(
        "noise", config, data=data, split=split, split_seeds=split_seeds, methods=csv_list(methods),
        tasks=csv_list(tasks), noise=csv_list(noise, float, "--noise"), seeds=seeds, out=out,
        models_dir=models, n_jobs=jobs, scheduler=scheduler,
    )


@bench_app.command("har")
@reports_data_errors
def bench_har(
    data: HarDataOption = None,
    predictions: Annotated[
        Optional[str],
        typer.Option(
            "--predictions", help="recognizer outputs in the data's predictions/ (hcn, i3d_rgb_dev3, ...) or a path",
            show_default=config_default("predictions"),
        ),
    ] = None,
    soft: Annotated[
        Optional[bool],
        typer.Option("--soft/--top1", help="feed probability vectors (.probs.npz) or top-1", show_default="--top1"),
    ] = None,
    outside_classes: Annotated[
        Optional[str],
        typer.Option(
            "--outside-classes", help="with --soft: drop the recognizer's classes outside the task, or count them as null",
            show_default=config_default("outside_classes"),
        ),
    ] = None,
    split: SplitOption = None,
    split_seeds: SplitSeedsOption = None,
    methods: MethodsOption = None,
    tasks: TasksOption = None,
    out: out_option("runs/har-<predictions>") = None,
    config: ConfigOption = None,
    models: ModelsOption = None,
    jobs: JobsOption = None,
    scheduler: SchedulerOption = None,
) -> None:
    """Every tracker on the test trials, fed a real recognizer's per-frame outputs."""
    _bench(
        "har", config, data=data, predictions=predictions, soft=soft, outside_classes=outside_classes, split=split,
        split_seeds=split_seeds,
        methods=csv_list(methods), tasks=csv_list(tasks), out=out,
        models_dir=models, n_jobs=jobs, scheduler=scheduler,
    )


@reports_data_errors
def reproduce(
    data: DataOption = None,
    out: Annotated[Path, typer.Option("--out", help="folder for both runs")] = Path("runs/reproduce"),
    split_seeds: SplitSeedsOption = None,
    methods: MethodsOption = None,
    models: ModelsOption = None,
    jobs: JobsOption = None,
    config: ConfigOption = None,
) -> None:
    """The paper's experiments: the noise benchmark, and the HAR benchmark where recognizer outputs exist."""
    from stagetrack.datasets import open_data

    # One models folder for both runs: the networks trained for the noise run serve the HAR run;
    # one opened data folder too.
    data_folder = open_data(data) if data is not None else None
    common = dict(data=data, data_folder=data_folder, split_seeds=split_seeds, methods=csv_list(methods), n_jobs=jobs, models_dir=models)
    _bench("noise", config, out=out / ("noise" if data is not None else "synthetic-noise"), **common)
    if data is None:
        note(
            "HAR benchmark: not run, synthetic trials have no recognizer outputs; "
            "`stagetrack reproduce --data DIR` runs it on IKEA ASM with DIR/ikea_asm/predictions/stgcn.json."
        )
    elif "stgcn" in data_folder.recognizer_names():
        _bench("har", config, out=out / "har-stgcn", predictions="stgcn", **common)
    else:
        note(f"HAR benchmark: not run, {data} holds no stgcn outputs (predictions/stgcn.json).")
