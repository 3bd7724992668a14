"""How real trials deviate from their task's script: skipped steps and extra action runs.

The deviations are those of the step alignment that derives the step ground truth
(:func:`stagetrack.steps.align`), so the report explains exactly how the labels were made.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from stagetrack.steps import align
from stagetrack.trial import Trial


@dataclass(frozen=True)
class ExtraRun:
    """A run of an action that matched no step, and when it started."""

    action: str
    start_s: float


@dataclass(frozen=True)
class TrialDeviations:
    """The skipped steps (by step name) and extra runs of one trial that departs from the script."""

    trial: str
    skipped: tuple[str, ...]
    extra: tuple[ExtraRun, ...]


@dataclass(frozen=True)
class TaskDeviations:
    """Per task: how many trials follow the script, how the others deviate, and how often each way."""

    task: str
    title: str
    n_trials: int
    n_following: int
    mean_length_s: float
    deviating: tuple[TrialDeviations, ...]
    tally: dict[str, int]
    """Deviation kind ("skipped step 3: pick up leg", "extra 'spin leg'") -> occurrences, commonest first
    (ties in order of first occurrence)."""


def deviation_report(trials: Sequence[Trial]) -> list[TaskDeviations]:
    """The deviations of every trial from its task's script, grouped by task (sorted by task name)."""
    by_task: dict[str, list[Trial]] = {}
    for trial in trials:
        by_task.setdefault(trial.task.name, []).append(trial)
    return [_task_deviations(by_task[name]) for name in sorted(by_task)]


def format_deviations(report: Sequence[TaskDeviations], untracked: Mapping[str, int] | None = None) -> str:
    """The report as Markdown; ``untracked`` (folder -> videos) names data left out for lack of a task."""
    sections = ["# Deviations from the task scripts"]
    sections += [_format_task(task) for task in report]
    if untracked:
        left_out = ", ".join(f"{count} videos of {folder}" for folder, count in untracked.items())
        sections.append(f"Not loaded: {left_out} (no task for this furniture).")
    return "\n\n".join(sections) + "\n"


def _task_deviations(trials: list[Trial]) -> TaskDeviations:
    task = trials[0].task
    deviating = [d for d in map(_trial_deviations, trials) if d.skipped or d.extra]
    tally = Counter(kind for d in deviating for kind in _kinds(d))
    return TaskDeviations(
        task=task.name,
        title=task.title or task.name,
        n_trials=len(trials),
        n_following=len(trials) - len(deviating),
        mean_length_s=float(np.mean([t.n_frames / t.fps for t in trials])),
        deviating=tuple(deviating),
        tally=dict(tally.most_common()),
    )


def _trial_deviations(trial: Trial) -> TrialDeviations:
    task = trial.task
    alignment = align(task, trial.actions)
    return TrialDeviations(
        trial=trial.name,
        skipped=tuple(task.step_name(step) for step in alignment.skipped),
        extra=tuple(ExtraRun(task.action_names[run.action], run.start / trial.fps) for run in alignment.extra_runs),
    )


def _skips(deviations: TrialDeviations) -> list[str]:
    return [f"skipped step {step}" for step in deviations.skipped]


def _kinds(deviations: TrialDeviations) -> list[str]:
    return _skips(deviations) + [f"extra {run.action!r}" for run in deviations.extra]


def _format_task(task: TaskDeviations) -> str:
    lines = [
        f"## {task.title} (`{task.task}`)",
        "",
        f"{task.n_trials} trials, mean length {task.mean_length_s:.1f} s; "
        f"{task.n_following} follow the script exactly, {len(task.deviating)} deviate.",
    ]
    if task.tally:
        lines += ["", "| deviation | count |", "|---|---:|"]
        lines += [f"| {kind} | {count} |" for kind, count in task.tally.items()]
        lines += [""] + [f"- `{d.trial}`: {_describe(d)}" for d in task.deviating]
    return "\n".join(lines)


def _describe(deviations: TrialDeviations) -> str:
    extras = [f"extra {run.action!r} at {run.start_s:.1f} s" for run in deviations.extra]
    return "; ".join(_skips(deviations) + extras)
