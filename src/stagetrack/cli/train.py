"""``stagetrack train``: fit a network tracker on a split's training trials and save it."""

from __future__ import annotations

from typing import Annotated

import typer
from typer._click.exceptions import BadParameter

from stagetrack.cli.common import (
    ConfigOption,
    DataOption,
    JobsOption,
    ModelsOption,
    SplitOption,
    TasksOption,
    console,
    csv_list,
    models_folder,
    note,
    reports_data_errors,
    setting_origin,
)


def network_method(method: str) -> str:
    """Typer callback: the method, if it names a tracker with a network to train and save."""
    from stagetrack.experiments import trains_network
    from stagetrack.trackers import TRACKERS, tracker_class

    networks = [name for name in TRACKERS if trains_network(tracker_class(name))]
    if method not in networks:
        raise BadParameter(f"{method!r} is not a network tracker (expected one of {', '.join(networks)})")
    return method


@reports_data_errors
def train(
    method: Annotated[
        str, typer.Option("--method", help="a network tracker: task-lstm, action-lstm, trial-lstm", callback=network_method)
    ],
    data: DataOption = None,
    split: SplitOption = None,
    seed: Annotated[int, typer.Option("--seed", help="split seed")] = 0,
    tasks: TasksOption = None,
    config: ConfigOption = None,
    models: ModelsOption = None,
    jobs: JobsOption = None,
) -> None:
    """Fit a network tracker on the training trials and save checkpoint + JSON sidecar (where the benchmarks look)."""
    from stagetrack.config import load_config
    from stagetrack.experiments import fit_trackers, load_trials
    from stagetrack.progress import Progress
    from stagetrack.splits import split_tasks

    options = dict(data=data, split=split, methods=[method], tasks=csv_list(tasks), models_dir=models, n_jobs=jobs)
    settings = load_config(config, **options)
    models_folder(settings, setting_origin(options, config))
    trials, source = load_trials(settings)
    notes: list[str] = []
    with Progress(console) as progress:
        fit_trackers(settings, {seed: split_tasks(trials, settings.split, seed)}, progress=progress, notes=notes)
    for line in notes:
        note(f"  {line}", markup=False)
    note(f"{method} fitted on {source} (split {settings.split}, seed {seed})", markup=False)
