"""Per-step duration statistics fitted on training trials, saved with the task they belong to."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from stagetrack.errors import DataError
from stagetrack.task import Task, describe_validation_error
from stagetrack.trial import Trial

# A step seen in only one training trial has no spread to measure; assume this fraction of its mean.
FALLBACK_RELATIVE_STD = 0.3


class FittedTask(BaseModel):
    """A task with the mean and std duration (seconds) of each step in its training trials."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    task: Task
    mean_s: list[float]
    std_s: list[float]
    n_trials: int
    trained_on: list[str] = []

    @model_validator(mode="after")
    def _one_value_per_step(self) -> FittedTask:
        for field in ("mean_s", "std_s"):
            if len(getattr(self, field)) != self.task.n_steps:
                raise ValueError(f"{field} must have one value per step ({self.task.n_steps})")
        return self

    def save(self, path: str | Path) -> None:
        """Write as JSON."""
        Path(path).write_text(self.model_dump_json(indent=2))

    @classmethod
    def load(cls, path: str | Path) -> FittedTask:
        """Read a file written by :meth:`save`."""
        try:
            return cls.model_validate_json(Path(path).read_text())
        except OSError as error:
            raise DataError(f"{path}: cannot read fitted task ({error.strerror})") from error
        except ValidationError as error:
            raise DataError(f"{path}: invalid fitted task: {describe_validation_error(error)}") from error


def step_durations(trial: Trial) -> np.ndarray:
    """Seconds spent in each step of the trial's task (0 for steps the trial never entered)."""
    return np.bincount(trial.steps, minlength=trial.task.n_steps) / trial.fps


def fit_durations(task: Task, trials: Sequence[Trial]) -> FittedTask:
    """Mean and std duration of every step over the trials in which the step occurs.

    A step that no training trial entered borrows the mean of the steps with the same action, or
    failing that of all steps, and gets a std of 0.3 times that mean, so that every tracker has a
    usable prior.
    """
    if not trials:
        raise DataError(f"task {task.name!r}: no training trials to fit step durations on")
    # By steps, not by name: a synthetic copy of a task (synthetic_<task>) has the same steps.
    others = sorted({t.task.name for t in trials if list(t.task.steps) != list(task.steps)})
    if others:
        raise DataError(f"task {task.name!r}: trials of task(s) {', '.join(others)} given, whose steps differ")
    durations = np.stack([step_durations(t) for t in trials])
    seen = durations > 0
    mean = np.array([durations[seen[:, s], s].mean() if seen[:, s].any() else np.nan for s in range(task.n_steps)])
    std = np.array(
        [durations[seen[:, s], s].std(ddof=1) if seen[:, s].sum() > 1 else np.nan for s in range(task.n_steps)]
    )
    mean = _fill_from_same_action(task, mean)
    std = np.where(np.isnan(std), FALLBACK_RELATIVE_STD * mean, std)
    # Zero spread would make a duration prior infinitely sharp; one frame is the resolution.
    std = np.maximum(std, 1.0 / task.fps)
    return FittedTask(
        task=task,
        mean_s=mean.tolist(),
        std_s=std.tolist(),
        n_trials=len(trials),
        trained_on=[t.name for t in trials],
    )


def _fill_from_same_action(task: Task, values: np.ndarray) -> np.ndarray:
    filled = values.copy()
    for step in np.flatnonzero(np.isnan(values)):
        same = (task.step_actions == task.step_actions[step]) & ~np.isnan(values)
        filled[step] = values[same].mean() if same.any() else np.nanmean(values)
    return filled
