"""The one tracker protocol, used alike by the benchmarks and the live service.

A tracker is built from a :class:`~stagetrack.durations.FittedTask` and constructor parameters
(scikit-learn style), may learn from training trials with :meth:`Tracker.fit` (learned attributes
end in an underscore), and then follows one trial a frame at a time (river style): ``reset()``,
then ``update(observation)`` per frame, which returns the current step index. The per-trial state
named in ``state_fields`` can be snapshotted with :meth:`Tracker.get_state` as plain JSON values
and restored with :meth:`Tracker.set_state`.

An observation is an action index of the task (hard) or a probability vector over the task's
actions (soft). Trackers that need a hard input take the most probable action.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from copy import deepcopy
from typing import Any, ClassVar, Union

import numpy as np

from stagetrack.durations import FittedTask
from stagetrack.observations import check_observations
from stagetrack.trial import Trial

Observation = Union[int, np.integer, np.ndarray]


def hard(observation: Observation) -> int:
    """The action index of an observation: itself if hard, the most probable action if soft."""
    if isinstance(observation, np.ndarray) and observation.ndim == 1:
        return int(observation.argmax())
    return int(observation)


class Tracker(ABC):
    """Online estimator of the current step of one trial."""

    name: ClassVar[str]
    #: False for reference decoders that look at the whole trial; they only support :meth:`predict`.
    online: ClassVar[bool] = True
    #: Attributes that make up the per-trial state, restored by :meth:`set_state`.
    state_fields: ClassVar[tuple[str, ...]] = ()

    def __init__(self, fitted: FittedTask) -> None:
        self.fitted = fitted
        self.task = fitted.task
        self.dt = 1.0 / fitted.task.fps

    def fit(self, trials: Sequence[Trial]) -> Tracker:
        """Learn from training trials; trackers without learned parts need nothing."""
        return self

    @abstractmethod
    def reset(self) -> None:
        """Start a new trial."""

    @abstractmethod
    def update(self, observation: Observation) -> int:
        """Take the next frame's observation and return the current step index."""

    def predict(self, observations: np.ndarray) -> np.ndarray:
        """Step estimate at every frame of a whole trial, fed one frame at a time from a reset."""
        observations = check_observations(self.task, observations)
        self.reset()
        return np.fromiter((self.update(o) for o in observations), dtype=np.int64, count=len(observations))

    def get_state(self) -> dict[str, Any]:
        """The per-trial state as JSON-serialisable values."""
        return {f: _to_plain(getattr(self, f)) for f in self.state_fields}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state returned by :meth:`get_state`."""
        missing = set(self.state_fields) - set(state)
        if missing:
            raise ValueError(f"{self.name} state lacks {sorted(missing)}")
        for f in self.state_fields:
            current = getattr(self, f, None)
            value = state[f]
            # Copies, so that the tracker never shares mutable state with the caller's snapshot.
            setattr(self, f, np.array(value, dtype=current.dtype) if isinstance(current, np.ndarray) else deepcopy(value))


def _to_plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    return value
