"""Synthetic trials of any task: step durations from the task's statistics, natural deviations.

For fast tests and the out-of-the-box demo only; reported results use the real data. Each trial
walks the step sequence: every core step is an action run followed, sometimes, by a null pause;
a step may be skipped, swapped with its neighbour or followed by an extra repetition of its
action, each at its own rate. The step ground truth comes from the same alignment as for real
trials (:func:`stagetrack.steps.label_steps`), so synthetic and real labels mean the same thing.

The built-in profiles (``builtin/synthetic_profiles.json``) were calibrated on the real trials of
both datasets with ``stagetrack data calibrate`` (:func:`calibrate`).

Synthetic trials never pass for real ones: their task is the built-in task renamed
(:func:`synthetic_task`: ``synthetic_lack_side_table``, "Lack Side Table (synthetic)", dataset
``synthetic-ikea_asm``), so every table, figure title and file name made from them says so.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from importlib import resources

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from stagetrack.durations import fit_durations
from stagetrack.errors import DataError
from stagetrack.steps import align
from stagetrack.task import NULL, Task, load_task
from stagetrack.trial import Trial, make_trial

#: What the name of a synthetic trial's task starts with.
SYNTHETIC_PREFIX = "synthetic_"


class DeviationRates(BaseModel):
    """How often, per core step, a worker departs from the script, and how often they pause."""

    model_config = ConfigDict(extra="forbid")

    skip: float = Field(default=0.02, ge=0, le=1)
    extra: float = Field(default=0.05, ge=0, le=1)
    swap: float = Field(default=0.01, ge=0, le=1)
    pause: float = Field(default=0.3, ge=0, le=1)
    pause_fraction: float = Field(default=0.2, ge=0, lt=1)


class SyntheticProfile(BaseModel):
    """Everything needed to draw trials of one task."""

    model_config = ConfigDict(extra="forbid")

    task: str
    mean_s: list[float]
    std_s: list[float]
    rates: DeviationRates = DeviationRates()
    calibrated_on: int = 0


def builtin_profiles() -> dict[str, SyntheticProfile]:
    """The HA4M-like and IKEA-like profiles that ship with stagetrack, by task name."""
    text = (resources.files("stagetrack") / "builtin" / "synthetic_profiles.json").read_text()
    return {name: SyntheticProfile.model_validate(p) for name, p in json.loads(text).items()}


def synthetic_task(task: Task) -> Task:
    """The task of synthetic trials drawn for ``task``, named, titled and attributed as synthetic."""
    return task.model_copy(
        update={
            "name": SYNTHETIC_PREFIX + task.name,
            "title": synthetic_title(task.title or task.name),
            "dataset": f"synthetic-{task.dataset}",
        }
    )


def synthetic_title(title: str) -> str:
    """A title marked as that of synthetic trials: "Lack Side Table (synthetic)"."""
    return f"{title} (synthetic)"


def synthetic_trials(profile: SyntheticProfile, n_trials: int, seed: int = 0) -> list[Trial]:
    """``n_trials`` trials of the profile's task (renamed by :func:`synthetic_task`), reproducible from ``seed``."""
    task = synthetic_task(load_task(profile.task))
    rng = np.random.default_rng([seed, n_trials])
    return [draw_trial(task, profile, rng, f"synthetic/{profile.task}/{i:03d}") for i in range(n_trials)]


def draw_trial(task: Task, profile: SyntheticProfile, rng: np.random.Generator, name: str) -> Trial:
    """One trial of ``task`` drawn from ``profile`` (a profile of that task's steps), step labels aligned."""
    return make_trial(task, name, _draw_actions(task, profile, rng), task.fps, subset=None)


def synthetic_dataset(n_trials: int = 40, seed: int = 0, tasks: Sequence[str] | None = None) -> list[Trial]:
    """``n_trials`` trials of every built-in task (or of ``tasks``), drawn from the calibrated profiles.

    The benchmarks' built-in default draws ``BenchConfig.synthetic_trials`` (15) per task.
    ``tasks`` are built-in task names, with or without the ``synthetic_`` prefix.
    """
    profiles = builtin_profiles()
    names = [name.removeprefix(SYNTHETIC_PREFIX) for name in tasks] if tasks else sorted(profiles)
    unknown = [name for name in names if name not in profiles]
    if unknown:
        raise DataError(f"no synthetic profile for task(s) {', '.join(unknown)}: expected some of {', '.join(profiles)}")
    return [trial for name in names for trial in synthetic_trials(profiles[name], n_trials, seed)]


def _draw_actions(task: Task, profile: SyntheticProfile, rng: np.random.Generator) -> np.ndarray:
    rates = profile.rates
    durations = _gamma(np.array(profile.mean_s), np.array(profile.std_s), rng)
    order = _core_order(task.n_steps, rates, rng)
    pieces = [np.full(_frames(durations[0], task.fps), NULL)]
    for step in order:
        action = task.step_actions[step]
        pause = rates.pause_fraction * durations[step] if rng.random() < rates.pause else 0.0
        # At least one frame, so that a step is only ever missing when it was skipped.
        pieces.append(np.full(max(_frames(durations[step] - pause, task.fps), 1), action))
        pieces.append(np.full(_frames(pause, task.fps), NULL))
        if rng.random() < rates.extra:
            # A repetition is a separate run of the same action, so a short pause comes first.
            pieces.append(np.full(_frames(0.5, task.fps), NULL))
            pieces.append(np.full(_frames(0.5 * durations[step], task.fps), action))
    pieces.append(np.full(_frames(durations[-1], task.fps), NULL))
    return np.concatenate(pieces)


def _core_order(n_steps: int, rates: DeviationRates, rng: np.random.Generator) -> list[int]:
    order = [s for s in range(1, n_steps - 1) if rng.random() >= rates.skip]
    for i in range(len(order) - 1):
        if rng.random() < rates.swap:
            order[i], order[i + 1] = order[i + 1], order[i]
    return order


def _gamma(mean: np.ndarray, std: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    # Gamma keeps durations positive and right-skewed, as human step times are.
    shape = (mean / std) ** 2
    return rng.gamma(shape, mean / shape)


def _frames(seconds: float, fps: float) -> int:
    return max(int(round(seconds * fps)), 0)


def calibrate(task: Task, trials: Sequence[Trial]) -> SyntheticProfile:
    """A profile whose durations and deviation rates are those measured on real trials of a task."""
    fitted = fit_durations(task, trials)
    alignments = [align(task, t.actions) for t in trials]
    n_core = (task.n_steps - 2) * len(trials)
    skips = sum(len(a.skipped) for a in alignments)
    extras = sum(len(a.extra_runs) for a in alignments)
    swaps = sum(_swaps(task, a) for a in alignments)
    runs = [r for a in alignments for r in a.runs]
    core_frames = sum(int(np.sum((t.steps > 0) & (t.steps < task.n_steps - 1))) for t in trials)
    core_null = sum(int(np.sum((t.steps > 0) & (t.steps < task.n_steps - 1) & (t.actions == NULL))) for t in trials)
    paused = sum(_pauses_after_runs(t, a) for t, a in zip(trials, alignments))
    pause_rate = paused / max(len(runs), 1)
    rates = DeviationRates(
        skip=max(skips - swaps, 0) / n_core,
        extra=max(extras - swaps, 0) / n_core,
        swap=swaps / n_core,
        pause=pause_rate,
        pause_fraction=min(core_null / max(core_frames, 1) / max(pause_rate, 1e-9), 0.9),
    )
    return SyntheticProfile(
        task=task.name, mean_s=fitted.mean_s, std_s=fitted.std_s, rates=rates, calibrated_on=len(trials)
    )


def _swaps(task: Task, alignment) -> int:
    """Skipped steps whose action is done, as an extra run, right after the next step's run."""
    count = 0
    for k, steps in enumerate(alignment.matched[:-1]):
        skipped_before = steps and steps[0] - 1 in alignment.skipped
        following = alignment.runs[k + 1]
        if skipped_before and not alignment.matched[k + 1] and following.action == task.step_actions[steps[0] - 1]:
            count += 1
    return count


def _pauses_after_runs(trial: Trial, alignment) -> int:
    return sum(1 for r in alignment.runs[:-1] if trial.actions[r.end] == NULL)
