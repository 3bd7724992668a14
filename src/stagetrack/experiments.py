"""The noise and recognizer benchmarks: every tracker on every test trial, scored per trial.

One run: load trials (a dataset folder or the synthetic default), split each task, fit step
durations and trackers on the training trials only, feed each test trial's observations to each
tracker (in parallel over trials), and score the estimates against the step ground truth.

Each input condition is an input source (:mod:`stagetrack.observations`): a noise level with a
noise seed, or a recognizer's outputs. A tracker whose fit depends on the source
(:meth:`~stagetrack.trackers.base.Tracker.input_key`) is fitted once per split and distinct key,
on the training trials' observations under that source; the others once per split.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Hashable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from rich.progress import Progress

from stagetrack.config import BenchConfig
from stagetrack.datasets import DataFolder, open_data
from stagetrack.datasets.synthetic import synthetic_dataset
from stagetrack.durations import FittedTask, fit_durations
from stagetrack.errors import DataError
from stagetrack.metrics import (
    calibration_counts,
    confusion,
    expected_calibration_error,
    forecast_errors,
    trial_metrics,
)
from stagetrack.observations import InputSource, SimulatedNoise
from stagetrack.splits import Split, split_tasks
from stagetrack.trackers import Tracker, make_tracker, tracker_class
from stagetrack.trial import Trial

#: Per-trial scores of trackers that report a confidence (and forecasts); NaN for the others.
FORECAST_METRICS = ("step_left_mae_s", "task_left_mae_s", "ece")


@dataclass
class Example:
    """One test trial's input and every method's estimate, for the example plots."""

    trial: Trial
    observations: np.ndarray
    predictions: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class BenchResult:
    """Per-trial scores, pooled confusion matrices and example trials of one run.

    ``calibration`` holds, per (task, condition, method) of the trackers that report a
    confidence, the pooled :func:`~stagetrack.metrics.calibration_counts` of the test trials.
    """

    per_trial: pd.DataFrame
    confusions: dict[tuple[str, str, str], np.ndarray]
    examples: dict[tuple[str, str], Example]
    notes: list[str]
    fitted: dict[tuple[int, str], FittedTask] = field(default_factory=dict)
    calibration: dict[tuple[str, str, str], np.ndarray] = field(default_factory=dict)


#: Fitted trackers of one task: method -> input key -> tracker.
FittedTrackers = dict[str, dict[Hashable, Tracker]]


@dataclass(frozen=True)
class _Job:
    split_seed: int
    trial: Trial
    trackers: FittedTrackers
    conditions: tuple[InputSource, ...]
    keep_example: bool


def load_trials(config: BenchConfig, folder: DataFolder | None = None) -> tuple[list[Trial], str]:
    """The run's trials and the name of where they came from (``folder``: the opened ``config.data``)."""
    if config.data is None:
        return synthetic_dataset(config.synthetic_trials, config.synthetic_seed, config.tasks), "synthetic"
    folder = folder or open_data(config.data)
    return folder.trials(config.tasks, ha4m_split=config.ha4m_split), str(config.data)


def run_benchmark(config: BenchConfig, progress: bool = True) -> BenchResult:
    """Run the benchmark that ``config`` describes."""
    folder = open_data(config.data) if config.data is not None else None
    trials, where = load_trials(config, folder)
    notes = [f"trials: {len(trials)} from {where}"]
    conditions = input_conditions(config, folder, trials, notes)
    jobs = list(_jobs(config, trials, conditions, notes))
    outputs = _run_parallel(jobs, config.n_jobs, progress)
    result = _collect(outputs, config.methods, "synthetic" if config.data is None else None, notes)
    result.fitted = {(j.split_seed, j.trial.task.name): _any_tracker(j.trackers).fitted for j in jobs}
    return result


def input_conditions(
    config: BenchConfig, folder: DataFolder | None, trials: list[Trial], notes: list[str]
) -> tuple[InputSource, ...]:
    """The run's input sources: every noise level and seed, or the configured recognizer's outputs.

    In a recognizer run every trial still takes part in the splits and in training (so the
    networks are those of the noise run); only test trials with outputs are scored.
    """
    if config.kind == "noise":
        return tuple(SimulatedNoise(p, seed) for p in config.noise for seed in range(config.seeds))
    if folder is None:
        raise DataError("synthetic data: bench har needs --data with recognizer outputs (predictions/<name>.json)")
    outputs = folder.recognizer(config.predictions, trials, soft=config.soft)
    skipped = sorted({t.task.name for t in trials if not outputs.covers(t)})
    if skipped:
        notes.append(f"no recognizer outputs for {', '.join(skipped)}: trained on, but left out of the scores")
    notes.append(f"recognizer: {outputs.name} ({'probabilities' if config.soft else 'top-1'})")
    return (outputs,)


def fit_trackers(
    config: BenchConfig, splits: dict[str, Split], split_seed: int, conditions: Sequence[InputSource] = ()
) -> dict[str, FittedTrackers]:
    """Trackers of every configured method for every task, fitted on the training trials only.

    Each tracker is given the training trials of every task (a generic method learns from all) and
    its task's validation trials; a tracker whose fit depends on the input source is fitted once
    per distinct :meth:`~stagetrack.trackers.base.Tracker.input_key` of ``conditions``. With
    ``config.models_dir``, networks are loaded from there, or trained and saved there.
    """
    train = [t for split in splits.values() for t in split.train]
    trackers: dict[str, FittedTrackers] = {}
    for name, split in splits.items():
        fitted = fit_durations(split.train[0].task, split.train)
        trackers[name] = {}
        for method in config.methods:
            cls = tracker_class(method)
            sources = {cls.input_key(source): source for source in conditions} or {None: None}
            trackers[name][method] = {
                key: _fit_one(config, method, fitted, train, split, split_seed, source)
                for key, source in sources.items()
            }
    return trackers


def _fit_one(
    config: BenchConfig, method: str, fitted: FittedTask, train: list[Trial], split: Split, split_seed: int,
    source: InputSource | None,
) -> Tracker:
    tracker = make_tracker(method, fitted, **config.method_params.get(method, {}))
    # Networks are stored by their training (nn.store); trackers that fit in a moment are refitted.
    if config.models_dir is not None and hasattr(tracker, "training_params"):
        from stagetrack.nn.store import load_or_fit

        return load_or_fit(
            tracker, train, config.models_dir, validation=split.validation, source=source,
            data_dir=config.data, split_seed=split_seed, split=config.split,
        )
    return tracker.fit(train, validation=split.validation, source=source)


def _any_tracker(trackers: FittedTrackers) -> Tracker:
    return next(iter(next(iter(trackers.values())).values()))


def _jobs(
    config: BenchConfig, trials: list[Trial], conditions: tuple[InputSource, ...], notes: list[str]
) -> Iterator[_Job]:
    for split_seed in range(config.split_seeds):
        splits = split_tasks(trials, config.split, split_seed)
        trackers = fit_trackers(config, splits, split_seed, conditions)
        for name, split in splits.items():
            if split_seed == 0:
                notes.append(f"{name}: {len(split.train)} train, {len(split.validation)} val, {len(split.test)} test")
            scored = [t for t in split.test if all(c.covers(t) for c in conditions)]
            for i, trial in enumerate(sorted(scored, key=lambda t: t.name)):
                keep_example = split_seed == 0 and i == 0
                yield _Job(split_seed, trial, trackers[name], conditions, keep_example)


def _run_parallel(jobs: list[_Job], n_jobs: int, progress: bool) -> list[tuple]:
    tasks = (delayed(_score_trial)(job) for job in jobs)
    outputs = []
    with Progress(disable=not progress, transient=True) as bar:
        done = bar.add_task("scoring test trials", total=len(jobs))
        for output in Parallel(n_jobs=n_jobs, return_as="generator_unordered")(tasks):
            outputs.append(output)
            bar.advance(done)
    return outputs


def _score_trial(job: _Job) -> tuple[list[dict], dict, dict, dict]:
    """Every tracker on every condition of one test trial (runs in a worker process)."""
    if "torch" in sys.modules:
        # One thread per worker: the parallelism is over trials, not inside a network.
        sys.modules["torch"].set_num_threads(1)
    trial = job.trial
    rows, confusions, examples, calibration = [], {}, {}, {}
    for condition in job.conditions:
        observations = condition.observations(trial)
        example = Example(trial, observations) if job.keep_example and _first_seed(condition) else None
        for method, by_key in job.trackers.items():
            tracker = by_key[tracker_class(method).input_key(condition)]
            predicted, forecast_scores, counts = _estimate(tracker, trial, observations)
            scores = trial_metrics(trial.steps, predicted, trial.fps) | forecast_scores
            rows.append(_row(job, trial, condition, method, tracker, scores))
            key = (trial.task.name, condition.label, method)
            _add_counts(confusions, key, confusion(trial.steps, predicted, trial.task.n_steps))
            if counts is not None:
                _add_counts(calibration, key, counts)
            if example is not None:
                example.predictions[method] = predicted
        if example is not None:
            examples[(trial.task.name, condition.label)] = example
    return rows, confusions, examples, calibration


def _estimate(tracker: Tracker, trial: Trial, observations: np.ndarray) -> tuple[np.ndarray, dict, np.ndarray | None]:
    """The tracker's steps on a trial and, if it reports a confidence, its forecast scores and calibration counts."""
    # Trackers that override estimate() report at least the probability of their step.
    if type(tracker).estimate is Tracker.estimate:
        return tracker.predict(observations), dict.fromkeys(FORECAST_METRICS, math.nan), None
    estimates = tracker.predict_estimates(observations)
    counts = calibration_counts(estimates.confidence, estimates.steps == trial.steps)
    scores = forecast_errors(
        trial.steps, estimates.step_remaining_s, estimates.task_remaining_s, trial.fps, trial.task.n_steps - 1
    )
    return estimates.steps, scores | {"ece": expected_calibration_error(counts)}, counts


def _first_seed(condition: InputSource) -> bool:
    return getattr(condition, "seed", 0) == 0


def _add_counts(confusions: dict, key: tuple, matrix: np.ndarray) -> None:
    """Pool a confusion matrix into ``confusions[key]``."""
    confusions[key] = confusions[key] + matrix if key in confusions else matrix


def _row(job: _Job, trial: Trial, condition: InputSource, method: str, tracker: Tracker, scores: dict) -> dict:
    return {
        "task": trial.task.name,
        "dataset": trial.task.dataset,
        "condition": condition.label,
        "noise": getattr(condition, "level", math.nan),
        "method": method,
        "online": tracker.online,
        "split_seed": job.split_seed,
        "noise_seed": getattr(condition, "seed", 0),
        "trial": trial.name,
        **scores,
    }


def _collect(outputs: list[tuple], methods: list[str], dataset_override: str | None, notes: list[str]) -> BenchResult:
    rows, confusions, examples, calibration = [], {}, {}, {}
    for trial_rows, trial_confusions, trial_examples, trial_calibration in outputs:
        rows.extend(trial_rows)
        for pooled, counts in ((confusions, trial_confusions), (calibration, trial_calibration)):
            for key, matrix in counts.items():
                _add_counts(pooled, key, matrix)
        examples.update(trial_examples)
    per_trial = pd.DataFrame(rows)
    # Methods keep the configured order (the paper's), which the tables then follow.
    per_trial["method"] = pd.Categorical(per_trial["method"], categories=methods)
    per_trial = per_trial.sort_values(["task", "noise", "condition", "method", "split_seed", "trial"])
    per_trial["method"] = per_trial["method"].astype(str)
    if dataset_override is not None:
        per_trial["dataset"] = dataset_override + "-" + per_trial["dataset"]
    return BenchResult(per_trial.reset_index(drop=True), confusions, examples, notes, calibration=calibration)

