"""The noise and recognizer benchmarks: every tracker on every test trial, scored per trial.

One run: load trials (a dataset folder or the synthetic default), split each task, fit step
durations and trackers on the training trials only, feed each test trial's observations to each
tracker (in parallel over trials), and score the estimates against the step ground truth.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from rich.progress import Progress

from stagetrack.config import BenchConfig
from stagetrack.datasets import find_ikea_folder, load_dataset
from stagetrack.datasets.ikea_asm import load_recognizer
from stagetrack.datasets.synthetic import synthetic_dataset
from stagetrack.durations import FittedTask, fit_durations
from stagetrack.errors import DataError
from stagetrack.metrics import confusion, trial_metrics
from stagetrack.observations import simulated_input
from stagetrack.splits import Split, split_tasks
from stagetrack.trackers import Tracker, make_tracker
from stagetrack.trial import Trial


@dataclass(frozen=True)
class Condition:
    """One input condition: a noise level with a noise seed, or a recognizer's outputs."""

    label: str
    noise: float = math.nan
    noise_seed: int = 0


@dataclass
class Example:
    """One test trial's input and every method's estimate, for the example plots."""

    trial: Trial
    observations: np.ndarray
    predictions: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass
class BenchResult:
    """Per-trial scores, pooled confusion matrices and example trials of one run."""

    per_trial: pd.DataFrame
    confusions: dict[tuple[str, str, str], np.ndarray]
    examples: dict[tuple[str, str], Example]
    notes: list[str]
    fitted: dict[tuple[int, str], FittedTask] = field(default_factory=dict)


@dataclass(frozen=True)
class _Job:
    split_seed: int
    trial: Trial
    trackers: dict[str, Tracker]
    conditions: tuple[Condition, ...]
    recognized: np.ndarray | None
    keep_example: bool


def load_trials(config: BenchConfig) -> tuple[list[Trial], str]:
    """The run's trials and the name of where they came from."""
    if config.data is None:
        return synthetic_dataset(config.synthetic_trials, config.synthetic_seed, config.tasks), "synthetic"
    return load_dataset(config.data, config.tasks, ha4m_split=config.ha4m_split), str(config.data)


def run_benchmark(config: BenchConfig, progress: bool = True) -> BenchResult:
    """Run the benchmark that ``config`` describes."""
    trials, source = load_trials(config)
    notes = [f"trials: {len(trials)} from {source}"]
    recognized: dict[str, np.ndarray] = {}
    if config.kind == "har":
        recognized = _recognizer_outputs(config, trials, notes)
    jobs = list(_jobs(config, trials, recognized, notes))
    outputs = _run_parallel(jobs, config.n_jobs, progress)
    result = _collect(outputs, config.methods, "synthetic" if config.data is None else None, notes)
    result.fitted = {(j.split_seed, j.trial.task.name): next(iter(j.trackers.values())).fitted for j in jobs}
    return result


def _recognizer_outputs(config: BenchConfig, trials: list[Trial], notes: list[str]) -> dict[str, np.ndarray]:
    """Per-frame recognizer outputs of the trials that have them.

    Every trial still takes part in the splits and in training (so the networks are those of the
    noise run); only test trials with outputs are scored.
    """
    folder = find_ikea_folder(config.data) if config.data is not None else None
    if folder is None:
        raise DataError(
            f"{config.data or 'synthetic data'}: bench har needs --data with recognizer outputs "
            "(an IKEA ASM folder with predictions/<name>.json)"
        )
    with_outputs = [t for t in trials if t.task.dataset == "ikea_asm"]
    skipped = sorted({t.task.name for t in trials} - {t.task.name for t in with_outputs})
    if skipped:
        notes.append(f"no recognizer outputs for {', '.join(skipped)}: trained on, but left out of the scores")
    notes.append(f"recognizer: {config.predictions} ({'probabilities' if config.soft else 'top-1'})")
    return load_recognizer(folder, config.predictions, with_outputs, soft=config.soft)


def _conditions(config: BenchConfig) -> tuple[Condition, ...]:
    if config.kind == "har":
        return (Condition(config.predictions),)
    return tuple(Condition(noise_label(p), p, seed) for p in config.noise for seed in range(config.seeds))


def noise_label(level: float) -> str:
    """A noise level as the paper prints it ("0.0", "0.3"), with more digits only where needed."""
    return f"{level:.1f}" if float(f"{level:.1f}") == level else f"{level:g}"


def fit_trackers(config: BenchConfig, splits: dict[str, Split], split_seed: int) -> dict[str, dict[str, Tracker]]:
    """Trackers of every configured method for every task, fitted on the training trials only.

    Each tracker is given the training trials of every task (a generic method learns from all);
    with ``config.models_dir``, networks are loaded from there, or trained and saved there.
    """
    train = [t for split in splits.values() for t in split.train]
    trackers: dict[str, dict[str, Tracker]] = {}
    for name, split in splits.items():
        fitted = fit_durations(split.train[0].task, split.train)
        trackers[name] = {}
        for method in config.methods:
            tracker = make_tracker(method, fitted, **config.method_params.get(method, {}))
            if config.models_dir is not None and hasattr(tracker, "save"):
                from stagetrack.nn.store import load_or_fit

                tracker = load_or_fit(
                    tracker, train, config.models_dir, validation=split.validation, data_dir=config.data,
                    split_seed=split_seed, split=config.split,
                )
            else:
                tracker.fit(train)
            trackers[name][method] = tracker
    return trackers


def _jobs(
    config: BenchConfig, trials: list[Trial], recognized: dict[str, np.ndarray], notes: list[str]
) -> Iterator[_Job]:
    conditions = _conditions(config)
    for split_seed in range(config.split_seeds):
        splits = split_tasks(trials, config.split, split_seed)
        trackers = fit_trackers(config, splits, split_seed)
        for name, split in splits.items():
            if split_seed == 0:
                notes.append(f"{name}: {len(split.train)} train, {len(split.validation)} val, {len(split.test)} test")
            scored = [t for t in split.test if config.kind == "noise" or t.name in recognized]
            for i, trial in enumerate(sorted(scored, key=lambda t: t.name)):
                keep_example = split_seed == 0 and i == 0
                yield _Job(split_seed, trial, trackers[name], conditions, recognized.get(trial.name), keep_example)


def _run_parallel(jobs: list[_Job], n_jobs: int, progress: bool) -> list[tuple]:
    tasks = (delayed(_score_trial)(job) for job in jobs)
    outputs = []
    with Progress(disable=not progress, transient=True) as bar:
        done = bar.add_task("scoring test trials", total=len(jobs))
        for output in Parallel(n_jobs=n_jobs, return_as="generator_unordered")(tasks):
            outputs.append(output)
            bar.advance(done)
    return outputs


def _score_trial(job: _Job) -> tuple[list[dict], dict, dict]:
    """Every tracker on every condition of one test trial (runs in a worker process)."""
    if "torch" in sys.modules:
        # One thread per worker: the parallelism is over trials, not inside a network.
        sys.modules["torch"].set_num_threads(1)
    trial = job.trial
    rows, confusions, examples = [], {}, {}
    for condition in job.conditions:
        observations = job.recognized if job.recognized is not None else simulated_input(
            trial, condition.noise, condition.noise_seed
        )
        example = Example(trial, observations) if job.keep_example and condition.noise_seed == 0 else None
        for method, tracker in job.trackers.items():
            predicted = tracker.predict(observations)
            scores = trial_metrics(trial.steps, predicted, trial.fps)
            rows.append(_row(job, trial, condition, method, tracker, scores))
            key = (trial.task.name, condition.label, method)
            _add_counts(confusions, key, confusion(trial.steps, predicted, trial.task.n_steps))
            if example is not None:
                example.predictions[method] = predicted
        if example is not None:
            examples[(trial.task.name, condition.label)] = example
    return rows, confusions, examples


def _add_counts(confusions: dict, key: tuple, matrix: np.ndarray) -> None:
    """Pool a confusion matrix into ``confusions[key]``."""
    confusions[key] = confusions[key] + matrix if key in confusions else matrix


def _row(job: _Job, trial: Trial, condition: Condition, method: str, tracker: Tracker, scores: dict) -> dict:
    return {
        "task": trial.task.name,
        "dataset": trial.task.dataset,
        "condition": condition.label,
        "noise": condition.noise,
        "method": method,
        "online": tracker.online,
        "split_seed": job.split_seed,
        "noise_seed": condition.noise_seed,
        "trial": trial.name,
        **scores,
    }


def _collect(outputs: list[tuple], methods: list[str], dataset_override: str | None, notes: list[str]) -> BenchResult:
    rows, confusions, examples = [], {}, {}
    for trial_rows, trial_confusions, trial_examples in outputs:
        rows.extend(trial_rows)
        for key, matrix in trial_confusions.items():
            _add_counts(confusions, key, matrix)
        examples.update(trial_examples)
    per_trial = pd.DataFrame(rows)
    # Methods keep the configured order (the paper's), which the tables then follow.
    per_trial["method"] = pd.Categorical(per_trial["method"], categories=methods)
    per_trial = per_trial.sort_values(["task", "noise", "condition", "method", "split_seed", "trial"])
    per_trial["method"] = per_trial["method"].astype(str)
    if dataset_override is not None:
        per_trial["dataset"] = dataset_override + "-" + per_trial["dataset"]
    return BenchResult(per_trial.reset_index(drop=True), confusions, examples, notes)

