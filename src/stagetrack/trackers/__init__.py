"""Every tracker behind one protocol (:class:`~stagetrack.trackers.base.Tracker`), found by name.

A method may name a variant with parameters in brackets, ``hsmm[lag_s=1]`` or
``hsmm[durations=geometric,skips=false]`` (values read as YAML scalars), so that variants of one
tracker run side by side in one benchmark under their own names.
"""

from __future__ import annotations

import inspect
import re
from importlib import import_module
from typing import Any

import yaml

from stagetrack.durations import FittedTask
from stagetrack.errors import DataError, check_ranges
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
    "hsmm": "stagetrack.trackers.hsmm:HSMM",
}
_VARIANT = re.compile(r"^([a-z0-9-]+)(?:\[(.*)\])?$")


def parse_method(method: str) -> tuple[str, dict[str, Any]]:
    """A method name and the parameters of its variant: ``"hsmm[lag_s=1]"`` -> ``("hsmm", {"lag_s": 1})``."""
    match = _VARIANT.match(method.strip())
    if not match and method.strip().partition("[")[0] in TRACKERS and method.count("[") > method.count("]"):
        raise DataError(f"method {method!r}: its bracket is not closed; expected name[param=value,...]")
    if not match or match.group(1) not in TRACKERS:
        name = match.group(1) if match else method
        raise DataError(f"unknown method {name!r}: expected one of {', '.join(TRACKERS)}, optionally as name[param=value,...]")
    params: dict[str, Any] = {}
    for item in filter(None, (part.strip() for part in (match.group(2) or "").split(","))):
        key, equals, value = item.partition("=")
        if not equals or not key.strip().isidentifier():
            raise DataError(f"method {method!r}: expected parameters as name=value, got {item!r}")
        params[key.strip()] = yaml.safe_load(value.strip())
    return match.group(1), params


def tracker_class(name: str) -> type[Tracker]:
    """The tracker class registered under ``name`` (or the method of a variant ``name[...]``)."""
    module, attribute = TRACKERS[parse_method(name)[0]].split(":")
    return getattr(import_module(module), attribute)


def tracker_params(name: str) -> list[str] | None:
    """The parameters a method's tracker takes (besides its fitted task); None if it takes any (``**kwargs``)."""
    parameters = list(inspect.signature(tracker_class(name).__init__).parameters.values())[2:]
    if any(p.kind is p.VAR_KEYWORD for p in parameters):
        return None
    return [p.name for p in parameters if p.kind is not p.VAR_POSITIONAL]


def check_params(name: str, params: dict[str, Any]) -> None:
    """A DataError naming the parameters of method ``name`` if ``params`` holds one it does not take, or one out of range."""
    accepted = tracker_params(name) if params else []
    unknown = [key for key in params if accepted is not None and key not in accepted]
    if unknown:
        takes = f"{parse_method(name)[0]} takes {', '.join(accepted) if accepted else 'none'}"
        raise DataError(f"method {name!r}: unexpected keyword argument {', '.join(map(repr, unknown))}; {takes}")
    if params:
        check_ranges(parse_method(name)[0], params, tracker_class(name).param_ranges)


def make_tracker(name: str, fitted: FittedTask, **params) -> Tracker:
    """A new tracker of method ``name`` for a fitted task; a variant's parameters come first, ``params`` win."""
    method, variant = parse_method(name)
    if not isinstance(fitted, FittedTask):
        raise DataError(f"{method}: expected a FittedTask (fit_durations(task, trials) or FittedTask.load(path)), "
                        f"got {type(fitted).__name__}")
    check_params(name, variant | params)
    try:
        return tracker_class(method)(fitted, **(variant | params))
    except TypeError as error:
        raise DataError(f"method {name!r}: {error}") from error


__all__ = [
    "TRACKERS", "Estimate", "Estimates", "Observation", "Tracker", "check_params", "make_tracker", "parse_method",
    "tracker_class", "tracker_params",
]
