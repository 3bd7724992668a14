"""Every tracker behind one protocol (:class:`~stagetrack.trackers.base.Tracker`), found by name."""

from __future__ import annotations

from importlib import import_module

from stagetrack.durations import FittedTask
from stagetrack.errors import DataError
from stagetrack.trackers.base import Estimate, Estimates, Observation, Tracker

# Imported on first use, so that the neural trackers need torch only when they are asked for.
TRACKERS: dict[str, str] = {
    "baseline": "stagetrack.trackers.baseline:Baseline",
    "baseline-prob": "stagetrack.trackers.baseline:BaselineProb",
    "hmm": "stagetrack.trackers.hmm:HMMFilter",
    "hmm-viterbi": "stagetrack.trackers.hmm:HMMViterbi",
    "task-lstm": "stagetrack.trackers.task_lstm:TaskLSTM",
    "action-lstm": "stagetrack.trackers.action_lstm:ActionLSTM",
    "trial-lstm": "stagetrack.trackers.trial_lstm:TrialLSTM",
}


def tracker_class(name: str) -> type[Tracker]:
    """The tracker class registered under ``name``."""
    if name not in TRACKERS:
        raise DataError(f"unknown method {name!r}: expected one of {', '.join(TRACKERS)}")
    module, attribute = TRACKERS[name].split(":")
    return getattr(import_module(module), attribute)


def make_tracker(name: str, fitted: FittedTask, **params) -> Tracker:
    """A new tracker of method ``name`` for a fitted task."""
    return tracker_class(name)(fitted, **params)


__all__ = ["TRACKERS", "Estimate", "Estimates", "Observation", "Tracker", "make_tracker", "tracker_class"]
