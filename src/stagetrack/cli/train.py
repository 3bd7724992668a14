"""``stagetrack train``: fit a network tracker on a split's training trials and save it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Optional

import typer
from typer._click.exceptions import BadParameter

from stagetrack.cli.common import (
    ConfigOption,
    DataOption,
    JobsOption,
    ModelsOption,
    SeedOption,
    SplitOption,
    TasksOption,
    check_tasks,
    console,
    csv_list,
    models_folder,
    note,
    real_task_name,
    reports_data_errors,
    setting_origin,
    synthetic_note,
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
    seed: SeedOption = 0,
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
    origin = setting_origin(options, config)
    check_tasks(settings.tasks, settings.data is None, origin("--tasks", "tasks"))
    models_folder(settings, origin)
    if settings.data is None:
        synthetic_note(settings.synthetic_trials, "the networks are for the synthetic tasks (synthetic_<task>), a demo")
    trials, source = load_trials(settings)
    splits = {seed: split_tasks(trials, settings.split, seed)}
    notes: list[str] = []
    with Progress(console) as progress:
        trackers = fit_trackers(settings, splits, progress=progress, notes=notes)
    for line in notes:
        note(f"  {line}", markup=False)
    for by_method in trackers[seed].values():
        for tracker in by_method[method].values():
            for line in _network_lines(tracker, settings.data, seed, config):
                note(f"  {line}", markup=False)
    note(f"{method} fitted on {source} (split {settings.split}, seed {seed})", markup=False)


def _network_lines(tracker: Any, data: Optional[Path], seed: int, config: Optional[Path]) -> list[str]:
    """Where a network was trained to or loaded from (checkpoint and sidecar), and how ``stagetrack serve`` runs it."""
    from stagetrack.experiments import shown_path
    from stagetrack.nn.store import sidecar_path

    task = tracker.task.name
    if not hasattr(tracker, "checkpoint_"):
        return [f"{tracker.name} · {task}: trained, not saved (no models folder)"]
    done, path = "loaded from" if tracker.checkpoint_loaded_ else "trained and saved in", tracker.checkpoint_
    checkpoint = shown_path(path)
    lines = [f"{tracker.name} · {task}: {done} {checkpoint} (description: {shown_path(sidecar_path(path))})"]
    serve = f"stagetrack serve --stations cell_1 --method {tracker.name} --model {checkpoint}"
    if data is None:
        # A bench run on the same synthetic trials and split writes the durations fitted on the same training trials.
        bench = f"stagetrack bench noise --tasks {real_task_name(task)} --methods baseline --noise 0"
        bench += f" --split-seeds {seed + 1}" if seed else ""
        bench += f" --config {shown_path(config)}" if config is not None else ""
        lines.append(
            f"serve it: `{serve} --fitted runs/synthetic-noise/fitted/{task}__split{seed}.json` (durations of the "
            f"synthetic task, written by `{bench}`; train writes none). "
            f"Trained on synthetic trials, it serves only {task} (e.g. `stagetrack replay --synthetic {real_task_name(task)}`), "
            f"not the real {real_task_name(task)}: train with --data DIR for that."
        )
    else:
        lines.append(
            f"serve it: `{serve} --task {task} --train-data {shown_path(Path(data))}` (durations fitted at start-up "
            f"on the folder's {task} trials; train writes none; or --fitted from a bench run's fitted/ folder)"
        )
    return lines
