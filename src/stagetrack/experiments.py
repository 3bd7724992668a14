"""The noise and recognizer benchmarks: every tracker on every test trial, scored per trial.

One run: load trials (a dataset folder or the synthetic default), split each task, fit step
durations and trackers on the training trials only (in parallel processes, one job per network
training), feed each test trial's observations to each tracker (in parallel over trials and
conditions), and score the estimates against the step ground truth. Both phases show their
progress (:mod:`stagetrack.progress`).

Each input condition is an input source (:mod:`stagetrack.observations`): a noise level with a
noise seed, or a recognizer's outputs. A tracker whose fit depends on the source
(:meth:`~stagetrack.trackers.base.Tracker.input_key`) is fitted once per split and distinct key,
on the training trials' observations under that source; the others once per split.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import Counter
from collections.abc import Hashable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from joblib import Parallel, delayed
from rich.console import Console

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
from stagetrack.progress import Progress, Relay
from stagetrack.reports.tables import condition_title, task_title
from stagetrack.scaleout import cluster, cluster_backend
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
    #: CPU seconds the worker processes spent, by phase: "fitting <method>" (summed over tasks
    #: and splits) and "scoring"; what a run costs whatever else the machine was doing.
    cpu_s: dict[str, float] = field(default_factory=dict)
    calibration: dict[tuple[str, str, str], np.ndarray] = field(default_factory=dict)


#: Fitted trackers of one task: method -> input key -> tracker.
FittedTrackers = dict[str, dict[Hashable, Tracker]]
#: The splits of a run: split seed -> task name -> split.
SplitsBySeed = dict[int, dict[str, Split]]


@dataclass(frozen=True)
class _Fit:
    """One tracker to fit: a method for a task of one split, under one input source."""

    method: str
    task: str
    key: Hashable
    source: InputSource | None


@dataclass
class _FitGroup:
    """Fits that run one after another in one worker process, because they share a training.

    A generic network (the action LSTM) is the same for every task of a split: its fits for all
    tasks form one group, so that the worker trains it once and reuses it (the tracker memoises it).
    """

    split_seed: int
    method: str
    label: str
    fits: list[_Fit]
    durations: dict[str, FittedTask]
    train: list[Trial]
    validation: dict[str, list[Trial]]
    trains_network: bool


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


def run_benchmark(config: BenchConfig, progress: bool = True, folder: DataFolder | None = None) -> BenchResult:
    """Run the benchmark that ``config`` describes; ``progress`` shows bars or status lines on stderr.

    ``folder``: ``config.data`` as already opened (:func:`~stagetrack.datasets.open_data`), for a
    caller that runs several benchmarks on it; None opens it here.
    """
    if folder is None and config.data is not None:
        folder = open_data(config.data)
    trials, where = load_trials(config, folder)
    notes = [f"trials: {len(trials)} from {where}"]
    conditions = input_conditions(config, folder, trials, notes)
    splits = {seed: split_tasks(trials, config.split, seed) for seed in range(config.split_seeds)}
    notes += [f"{name}: {len(s.train)} train, {len(s.validation)} val, {len(s.test)} test" for name, s in splits[0].items()]
    cpu_s: dict[str, float] = {}
    with cluster(config.scheduler) as client, Progress(Console(stderr=True), enabled=progress) as shown:
        trackers = fit_trackers(config, splits, conditions, shown, notes, cpu_s)
        # Fits stay local (their progress relays to this process); scoring may go to a cluster.
        jobs = list(_jobs(splits, trackers, conditions))
        if not jobs:
            raise DataError(f"{where}: no test trial to score (with recognizer outputs, where the run reads them)")
        with cluster_backend(client):
            outputs = _run_parallel(jobs, config.n_jobs, shown, cpu_s)
    result = _collect(outputs, config.methods, notes)
    result.cpu_s = {phase: round(seconds, 1) for phase, seconds in cpu_s.items()}
    result.fitted = {
        (seed, name): _any_tracker(by_method).fitted
        for seed, by_task in trackers.items() for name, by_method in by_task.items()
    }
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
    outputs = folder.recognizer(config.predictions, trials, soft=config.soft, outside=config.outside_classes)
    notes.extend(_uncovered_notes(trials, outputs))
    kind = f"probabilities, classes outside the task: {config.outside_classes}" if config.soft else "top-1"
    notes.append(f"recognizer: {outputs.name} ({kind})")
    return (outputs,)


def _uncovered_notes(trials: Sequence[Trial], outputs: InputSource) -> list[str]:
    """What the run says of trials without recognizer outputs: whole tasks, and each trial of a task that has some."""
    notes = []
    for task in dict.fromkeys(t.task.name for t in trials):
        own = [t for t in trials if t.task.name == task]
        missing = [t.name for t in own if not outputs.covers(t)]
        if len(missing) == len(own):
            notes.append(
                f"no recognizer outputs for {task}: left out of the scores and given no trackers of its own;"
                " its trials still train the trackers that learn from every task"
            )
        elif missing:
            notes.append(
                f"no recognizer outputs for {len(missing)} of the {len(own)} trials of {task} ({', '.join(missing)}):"
                " not scored where they are test trials; where they are training trials, only their labels are learnt from"
            )
    return notes


def fit_trackers(
    config: BenchConfig,
    splits: SplitsBySeed,
    conditions: Sequence[InputSource] = (),
    progress: Progress | None = None,
    notes: list[str] | None = None,
    cpu_s: dict[str, float] | None = None,
) -> dict[int, dict[str, FittedTrackers]]:
    """Trackers of every configured method for every task and split seed, fitted on the training trials only.

    Each tracker is given the training trials of every task of its split (a generic method learns
    from all) and its task's validation trials; a tracker whose fit depends on the input source is
    fitted once per distinct :meth:`~stagetrack.trackers.base.Tracker.input_key` of ``conditions``.
    With ``config.models_dir``, networks are loaded from there, or trained and saved there. The
    fits run in ``config.n_jobs`` processes, one job per :class:`_FitGroup`; ``progress`` shows
    every training's epochs; ``notes`` gets a line on the networks trained and loaded, ``cpu_s``
    the CPU seconds of each method's fits ("fitting <method>").
    """
    progress = progress or Progress(Console(stderr=True), enabled=False)
    groups = sorted(_fit_groups(config, splits, conditions), key=_expected_cost, reverse=True)
    trackers: dict[int, dict[str, FittedTrackers]] = {seed: {} for seed in splits}
    trained, loaded_from = [], []
    overall = progress.add("fitting trackers", total=len(groups))
    with progress.relays() as hub:
        calls = (
            delayed(_fit_group)(i, config, group, hub.relay(i, f"training {group.label}"))
            for i, group in enumerate(groups)
        )
        for i, fitted, did_train, origin, seconds in Parallel(n_jobs=config.n_jobs, return_as="generator_unordered")(calls):
            for fit, tracker in zip(groups[i].fits, fitted):
                trackers[groups[i].split_seed].setdefault(fit.task, {}).setdefault(fit.method, {})[fit.key] = tracker
            trained += [groups[i].label] if did_train else []
            loaded_from += [origin] if groups[i].trains_network and not did_train else []
            if cpu_s is not None:
                phase = f"fitting {groups[i].method}"
                cpu_s[phase] = cpu_s.get(phase, 0.0) + seconds
            progress.update(overall, advance=1)
    if notes is not None and any(g.trains_network for g in groups):
        notes.append(networks_note(len(trained), loaded_from, config.models_dir))
    # Tasks and methods in the configured order, whatever order the groups finished in.
    return {
        seed: {name: {m: by_task[name][m] for m in config.methods} for name in splits[seed] if name in by_task}
        for seed, by_task in trackers.items()
    }


def networks_note(trained: int, loaded_from: Sequence[Path | None], models_dir: Path | None) -> str:
    """The run's line on its networks: how many were trained (and where saved), how many loaded and from where.

    ``loaded_from`` holds the folder of every network loaded; it begins "networks: N trained, M loaded",
    which ``benchmarks/readme_tables.py`` reads.
    """
    counts = Counter(shown_path(folder) for folder in loaded_from if folder is not None)
    sources = ", ".join(f"{n} from {folder}" for folder, n in counts.items())
    where = f" from {next(iter(counts))}" if len(counts) == 1 else f" ({sources})" if counts else ""
    saved = f"; saved in {models_dir}" if trained and models_dir is not None else ""
    return f"networks: {trained} trained, {len(loaded_from)} loaded{where}{saved}"


def shown_path(path: Path) -> str:
    """A path as the user would type it: relative to the working folder when inside it."""
    relative = os.path.relpath(path)
    return Path(path).as_posix() if relative.startswith("..") else Path(relative).as_posix()


def _fit_groups(config: BenchConfig, splits: SplitsBySeed, conditions: Sequence[InputSource]) -> Iterator[_FitGroup]:
    """Every fit of the run, grouped by split, method and shared training.

    A task with no test trial to score under ``conditions`` (no recognizer outputs) gets no
    trackers: they would be trained and never scored. Its trials still train every task's trackers.
    """
    for seed, by_task in splits.items():
        train = [t for split in by_task.values() for t in split.train]
        durations = {name: fit_durations(split.train[0].task, split.train) for name, split in by_task.items()}
        validation = {name: split.validation for name, split in by_task.items()}
        fitted_tasks = [name for name, split in by_task.items() if not conditions or _scored_trials(split, conditions)]
        for method in config.methods:
            cls = tracker_class(method)
            sources = {cls.input_key(source): source for source in conditions} or {None: None}
            grouped: dict[Hashable, list[_Fit]] = {}
            for name in fitted_tasks:
                tracker = make_tracker(method, durations[name], **config.method_params.get(method, {}))
                for key, source in sources.items():
                    grouped.setdefault((key, _shared_training(tracker, train)), []).append(_Fit(method, name, key, source))
            for fits in grouped.values():
                tasks = list(dict.fromkeys(f.task for f in fits))
                what = task_title(tasks[0]) if len(tasks) == 1 else f"{len(tasks)} tasks"
                label = f"{method} · {what} · split {seed}"
                yield _FitGroup(seed, method, label, fits, durations, train, validation, trains_network(cls))


def _shared_training(tracker: Tracker, train: list[Trial]) -> Hashable:
    """What a network's training depends on besides its task (its training trials), else the task."""
    if hasattr(tracker, "training_trials"):
        return frozenset(t.name for t in tracker.training_trials(train))
    return tracker.task.name


def _expected_cost(group: _FitGroup) -> tuple[bool, int]:
    """Networks first, then the most frames of the group's tasks: the longest jobs should start first."""
    tasks = {fit.task for fit in group.fits}
    return group.trains_network, sum(t.n_frames for t in group.train if t.task.name in tasks)


def _fit_group(
    index: int, config: BenchConfig, group: _FitGroup, relay: Relay
) -> tuple[int, list[Tracker], bool, Path | None, float]:
    """Fit a group's trackers one after another (in a worker process).

    Also whether a network was trained, the folder a saved network was found in (None if none),
    and the CPU seconds.
    """
    started = time.process_time()
    _one_torch_thread()
    steps: list[int] = []
    with _reporting_training(group.trains_network, relay, steps):
        fitted = [
            _fit_one(config, fit.method, group.durations[fit.task], group.train, group.validation[fit.task],
                     group.split_seed, fit.source)
            for fit in group.fits
        ]
    # The group's fits share one training: its first tracker says where a saved network came from.
    origin = fitted[0].checkpoint_.parent if getattr(fitted[0], "checkpoint_loaded_", False) else None
    return index, fitted, bool(steps), origin, time.process_time() - started


@contextmanager
def _reporting_training(neural: bool, relay: Relay, steps: list[int]) -> Iterator[None]:
    """Relay every optimiser step of the networks trained inside as "epoch e/E"; record the steps."""
    if not neural:
        yield
        return
    from stagetrack.nn.training import reporting_steps

    def report(step: int, total: int, epochs: int) -> None:
        steps.append(step)
        relay(step, total, f"epoch {min(epochs, (step - 1) * epochs // total + 1)}/{epochs}")

    with reporting_steps(report):
        yield


def _one_torch_thread() -> None:
    if "torch" in sys.modules:
        # One thread per worker: the parallelism is over jobs, not inside a network.
        sys.modules["torch"].set_num_threads(1)


def trains_network(tracker: Tracker | type[Tracker]) -> bool:
    """True for a tracker (or tracker class) with a network, which a models folder stores."""
    return hasattr(tracker, "training_params")


def _fit_one(
    config: BenchConfig, method: str, fitted: FittedTask, train: list[Trial], validation: list[Trial],
    split_seed: int, source: InputSource | None,
) -> Tracker:
    tracker = make_tracker(method, fitted, **config.method_params.get(method, {}))
    return fit_tracker(
        tracker, train, validation, source, config.models_dir,
        data_dir=config.data, split_seed=split_seed, split=config.split,
    )


def fit_tracker(
    tracker: Tracker, train: list[Trial], validation: list[Trial], source: InputSource | None,
    models_dir: str | Path | None = None, **description: Any,
) -> Tracker:
    """``tracker`` fitted on ``train``; a network is loaded from ``models_dir`` if saved there, else trained and saved.

    ``description`` (``data_dir``, ``split_seed``, ``split``) goes into a newly saved network's sidecar.
    """
    # Networks are stored by their training (nn.store); trackers that fit in a moment are refitted.
    if models_dir is not None and trains_network(tracker):
        from stagetrack.nn.store import load_or_fit

        return load_or_fit(tracker, train, models_dir, validation=validation, source=source, **description)
    return tracker.fit(train, validation=validation, source=source)


def _any_tracker(trackers: FittedTrackers) -> Tracker:
    return next(iter(next(iter(trackers.values())).values()))


def _scored_trials(split: Split, conditions: Sequence[InputSource]) -> list[Trial]:
    """The split's test trials that every condition has input for, by name."""
    return sorted((t for t in split.test if all(c.covers(t) for c in conditions)), key=lambda t: t.name)


def _jobs(
    splits: SplitsBySeed, trackers: dict[int, dict[str, FittedTrackers]], conditions: tuple[InputSource, ...]
) -> Iterator[_Job]:
    """One job per test trial and condition, condition after condition (so that their bars fill in turn)."""
    for condition in conditions:
        for split_seed, by_task in splits.items():
            for name, split in by_task.items():
                scored = _scored_trials(split, conditions)
                if not scored:
                    continue
                # A job carries only the trackers of its condition's input key.
                fitted = {
                    method: {key: by_key[key]}
                    for method, by_key in trackers[split_seed][name].items()
                    for key in [tracker_class(method).input_key(condition)]
                }
                for i, trial in enumerate(scored):
                    yield _Job(split_seed, trial, fitted, (condition,), split_seed == 0 and i == 0)


def _run_parallel(jobs: list[_Job], n_jobs: int, progress: Progress, cpu_s: dict[str, float]) -> list[tuple]:
    tasks = (delayed(_score_job)(job) for job in jobs)
    per_condition = Counter(_condition_title(job.conditions[0]) for job in jobs)
    bars = {title: progress.add(f"scoring {title}", total=n, queued=True) for title, n in per_condition.items()}
    outputs = []
    for title, output, seconds in Parallel(n_jobs=n_jobs, return_as="generator_unordered")(tasks):
        outputs.append(output)
        cpu_s["scoring"] = cpu_s.get("scoring", 0.0) + seconds
        progress.update(bars[title], advance=1)
    return outputs


def _score_job(job: _Job) -> tuple[str, tuple[list[dict], dict, dict, dict], float]:
    """A job's condition, its scores and its CPU seconds: the condition names the progress bar to move."""
    started = time.process_time()
    output = _score_trial(job)
    return _condition_title(job.conditions[0]), output, time.process_time() - started


def _condition_title(condition: InputSource) -> str:
    """"noise 0.3" (every seed of a level shares one bar) or "recognizer stgcn"."""
    return condition_title(condition.label, isinstance(condition, SimulatedNoise))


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


def _collect(outputs: list[tuple], methods: list[str], notes: list[str]) -> BenchResult:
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
    per_trial = per_trial.sort_values(["task", "noise", "condition", "method", "split_seed", "noise_seed", "trial"])
    per_trial["method"] = per_trial["method"].astype(str)
    return BenchResult(per_trial.reset_index(drop=True), confusions, examples, notes, calibration=calibration)

