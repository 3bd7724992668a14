"""``stagetrack train``: fit a network tracker on a split's training trials and save it."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from stagetrack.cli.common import ConfigOption, DataOption, SplitOption, TasksOption, console, csv_list, reports_data_errors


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

    settings = load_config(config, data=data, split=split, methods=[method], tasks=csv_list(tasks), models_dir=out)
    trials, source = load_trials(settings)
    fit_trackers(settings, split_tasks(trials, settings.split, seed), seed)
    for path in sorted(out.rglob("*.pt")):
        console.print(f"[green]saved[/green] {path}", highlight=False)
    console.print(f"{method} trained on {source} (split {settings.split}, seed {seed})", highlight=False)
