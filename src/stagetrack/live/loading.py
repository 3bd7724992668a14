"""A station's tracker from its :class:`~stagetrack.live.config.TrackerSpec`: fitted file, saved model or start-up fit.

The same registry and the same classes as the benchmarks (:func:`stagetrack.trackers.tracker_class`):
a method whose class has a class method ``load(path, fitted, **params)`` (the networks and
``hsmm``; ``params`` may only change their ``inference_params``) is loaded from ``model``; any
other is built from the fitted durations and, with ``train_data``, fitted on that folder's trials
at start-up.
"""

from __future__ import annotations

import copy
import logging
import sys
from collections.abc import Iterable, Sequence
from typing import TypeVar

from stagetrack.datasets import open_data
from stagetrack.durations import FittedTask, fit_durations
from stagetrack.errors import DataError
from stagetrack.live.config import TrackerSpec, same_task
from stagetrack.task import load_task
from stagetrack.trackers import Tracker, tracker_class
from stagetrack.trial import Trial

log = logging.getLogger(__name__)

T = TypeVar("T", Tracker, type[Tracker])


def build_tracker(spec: TrackerSpec) -> Tracker:
    """A ready tracker (reset, at step 0) as ``spec`` describes; a DataError naming what is wrong."""
    cls = _online(tracker_class(spec.method))
    trials = _training_trials(spec)
    fitted = _fitted_task(spec, trials)
    if spec.model is None:
        return fitted_tracker(spec.method, fitted, trials, spec.params, where=spec.train_data)
    if not callable(getattr(cls, "load", None)):
        raise DataError(f"{spec.model}: method {spec.method!r} has no saved models; drop 'model'")
    tracker = _online(cls.load(spec.model, fitted, **spec.params))
    tracker.reset()
    return tracker


def fitted_tracker(method: str, fitted: FittedTask, trials: Sequence[Trial] = (), params: dict | None = None,
                   where: object = None) -> Tracker:
    """An online tracker of ``method`` for ``fitted``, fitted on ``trials`` when there are any, and reset."""
    tracker = _online(tracker_class(method)(fitted, **(params or {})))
    if trials:
        log.info("fitting %s on %d trials of %s", method, len(trials), where or "the given trials")
        tracker.fit(trials)
    try:
        tracker.reset()
    except DataError as error:
        raise DataError(f"method {method!r}: {error}; give 'model' (a saved network) or 'train_data'") from error
    return tracker


def _online(tracker: T) -> T:
    """The tracker (or tracker class), if it is online: some are offline by class, a lagged hsmm by its parameters."""
    if not tracker.online:
        raise DataError(f"method {tracker.name!r} is an offline decoder (it needs the whole trial or looks ahead); "
                        "it cannot run live")
    return tracker


def build_trackers(specs: dict[str, TrackerSpec]) -> dict[str, Tracker]:
    """One tracker per station; stations with equal specs share one fit and get copies of it."""
    built: dict[str, Tracker] = {}
    trackers = {}
    for station, spec in specs.items():
        key = spec.key()
        if key not in built:
            built[key] = build_tracker(spec)
        trackers[station] = copy.deepcopy(built[key])
    if "torch" in sys.modules:
        # Many small networks, one frame at a time: one thread each is fastest and leaves the cores to the stations.
        sys.modules["torch"].set_num_threads(1)
    return trackers


def _training_trials(spec: TrackerSpec) -> list[Trial]:
    if spec.train_data is None:
        return []
    trials = open_data(spec.train_data).trials()
    unknown = set(spec.exclude) - {t.name for t in trials}
    if unknown:
        raise DataError(f"{spec.train_data}: 'exclude' names trials that are not there: {sorted(unknown)}")
    return [t for t in trials if t.name not in spec.exclude]


def _fitted_task(spec: TrackerSpec, trials: Iterable[Trial]) -> FittedTask:
    if spec.fitted is not None:
        fitted = FittedTask.load(spec.fitted)
        if spec.task is not None and not same_task(load_task(spec.task).name, fitted.task.name):
            raise DataError(f"{spec.fitted}: fitted for task {fitted.task.name!r}, but the station's task is {spec.task!r}")
        return fitted
    task = load_task(spec.task)
    own = [t for t in trials if t.task.name == task.name]
    if not own:
        raise DataError(f"{spec.train_data}: no trials of task {task.name!r} to fit step durations on")
    return fit_durations(task, own)
