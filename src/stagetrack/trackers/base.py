"""The one tracker protocol, used alike by the benchmarks and the live service.

A tracker is built from a :class:`~stagetrack.durations.FittedTask` and constructor parameters
(scikit-learn style), may learn from training trials with :meth:`Tracker.fit` (learned attributes
end in an underscore), and then follows one trial a frame at a time (river style): ``reset()``,
then ``update(observation)`` per frame, which returns the current step index, and
``estimate()``, which says what else the tracker knows after that frame (how sure it is, how long
the step and the task still take). The per-trial state named in ``state_fields`` can be
snapshotted with :meth:`Tracker.get_state` as plain JSON values and restored with
:meth:`Tracker.set_state`.

An observation is an action index of the task (hard) or a probability vector over the task's
actions (soft). ``update`` checks it against the task and raises a one-line
:class:`~stagetrack.errors.DataError` for anything else: trackers read their input through
:meth:`Tracker._observation`, whose fast paths keep the check to a few percent of a frame's cost,
or check the common cases inline and hand the rest to :meth:`Tracker._checked`.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Hashable, Mapping, Sequence
from copy import deepcopy
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Union

import numpy as np

from stagetrack.durations import FittedTask
from stagetrack.errors import DataError, Range
from stagetrack.observations import check_observations
from stagetrack.trial import Trial

if TYPE_CHECKING:
    from stagetrack.observations import InputSource

Observation = Union[int, np.integer, np.ndarray]
# The dtype kinds a soft vector's fast path takes (bool, integers, floats); others (object, complex) take the full check.
NUMERIC_KINDS = "biuf"


@dataclass(frozen=True)
class Estimate:
    """What a tracker knows after a frame; fields a tracker cannot tell are None.

    ``confidence`` is the posterior probability of ``step``; ``step_remaining_s`` the expected
    seconds until the current step ends; ``task_remaining_s`` the expected seconds until the last
    step (the null step after the assembly) begins; ``step_starts_s`` the expected seconds from now
    until each later step begins, for steps ``step + 1 .. n_steps - 1``.
    """

    step: int
    confidence: float | None = None
    step_remaining_s: float | None = None
    task_remaining_s: float | None = None
    step_starts_s: tuple[float, ...] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values."""
        values = asdict(self)
        if self.step_starts_s is not None:
            values["step_starts_s"] = list(self.step_starts_s)
        return values


@dataclass(frozen=True)
class Estimates:
    """Per-frame estimates of a whole trial, as arrays (NaN where the tracker cannot tell)."""

    steps: np.ndarray
    confidence: np.ndarray
    step_remaining_s: np.ndarray
    task_remaining_s: np.ndarray


class Tracker(ABC):
    """Online estimator of the current step of one trial."""

    name: ClassVar[str]
    #: False for reference decoders that look at the whole trial; they only support :meth:`predict`.
    online: ClassVar[bool] = True
    #: Attributes that make up the per-trial state, restored by :meth:`set_state` (``step_`` always is).
    state_fields: ClassVar[tuple[str, ...]] = ()
    #: What each numeric constructor parameter must satisfy; checked by the constructor and by
    #: :func:`~stagetrack.trackers.check_params` before a run starts.
    param_ranges: ClassVar[Mapping[str, Range]] = {}
    #: State fields that cannot be negative (probabilities, times): :meth:`set_state` refuses a negative value.
    nonnegative_fields: ClassVar[tuple[str, ...]] = ()
    #: Constructor parameters that a saved tracker may be loaded with anew: they leave its fit as it is.
    inference_params: ClassVar[tuple[str, ...]] = ()

    def __init__(self, fitted: FittedTask) -> None:
        self.fitted = fitted
        self.task = fitted.task
        self.dt = 1.0 / fitted.task.fps
        self._n_actions = fitted.task.n_actions
        self._soft_shape = (fitted.task.n_actions,)
        self.step_ = 0

    @classmethod
    def check_inference_settings(cls, path: object, settings: Mapping[str, Any]) -> None:
        """A DataError naming ``path`` if loading the tracker saved there cannot take ``settings``."""
        fixed = sorted(set(settings) - set(cls.inference_params))
        if fixed:
            changeable = ", ".join(cls.inference_params) or "none"
            raise DataError(f"{path}: {fixed} cannot be changed on loading a saved {cls.name}: they are its fit's "
                            f"(loading can change: {changeable})")

    @classmethod
    def input_key(cls, source: InputSource) -> Hashable | None:
        """What of the input source :meth:`fit` depends on; None when the fit ignores the source.

        A benchmark fits one tracker per split and distinct key, so a tracker that learns the
        recognizer's errors is fitted once per recognizer (or noise level), the others once.
        """
        return None

    def fit(
        self,
        trials: Sequence[Trial],
        validation: Sequence[Trial] = (),
        source: InputSource | None = None,
    ) -> Tracker:
        """Learn from training trials (and choose settings on ``validation``) under the input ``source``.

        Trackers without learned parts need nothing. ``source`` gives the observations the tracker
        will be fed (simulated noise, a recognizer's outputs) for any trial, training trials included.
        """
        return self

    @abstractmethod
    def reset(self) -> None:
        """Start a new trial."""

    @abstractmethod
    def update(self, observation: Observation) -> int:
        """Take the next frame's observation, set ``step_`` and return the current step index.

        A hard observation must be an action index of the task, a soft one a vector of
        ``n_actions`` finite values (an array, list or tuple); anything else raises a
        :class:`DataError`. ``hsmm`` also refuses negative values; the rule trackers read only the
        top action.
        """

    def estimate(self) -> Estimate:
        """What the tracker knows after the latest frame: at least the current step."""
        return Estimate(int(self.step_))

    def predict(self, observations: np.ndarray) -> np.ndarray:
        """Step estimate at every frame of a whole trial, fed one frame at a time from a reset."""
        self.reset()
        return np.fromiter(map(self.update, _frames(self.task, observations)), np.int64, len(observations))

    def predict_estimates(self, observations: np.ndarray) -> Estimates:
        """Every frame's :class:`Estimate` of a whole trial, from a reset, as arrays."""
        self.reset()
        rows = []
        for observation in _frames(self.task, observations):
            self.update(observation)
            e = self.estimate()
            rows.append((e.step, *(math.nan if v is None else v for v in
                                   (e.confidence, e.step_remaining_s, e.task_remaining_s))))
        table = np.array(rows, dtype=float).reshape(-1, 4)
        return Estimates(table[:, 0].astype(np.int64), table[:, 1], table[:, 2], table[:, 3])

    def get_state(self) -> dict[str, Any]:
        """The per-trial state as JSON-serialisable values."""
        return {f: _to_plain(getattr(self, f)) for f in ("step_", *self.state_fields)}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state returned by :meth:`get_state`; a DataError, and the state left as it was, if it does not fit.

        Every field is checked against the tracker's own before any is set: the same fields (a
        state of another tracker has others), arrays of the task's sizes (a state of another task
        has others), scalars of the same kind.
        """
        fields = ("step_", *self.state_fields)
        if not isinstance(state, dict):
            raise DataError(f"{self.name}: state is {type(state).__name__}, expected a dict from get_state()")
        missing, extra = set(fields) - set(state), set(state) - set(fields)
        if missing or extra:
            problem = f"lacks {sorted(missing)}" if missing else f"holds fields {sorted(extra)} this tracker does not have"
            raise DataError(f"{self.name}: state {problem} (expected {list(fields)}: a state of another tracker?)")
        step = state["step_"]
        if not isinstance(step, (int, np.integer)) or isinstance(step, bool) or not 0 <= step < self.task.n_steps:
            raise DataError(f"{self.name}: state's step_ is {step!r}, expected an int 0..{self.task.n_steps - 1}")
        values = {f: self._restored(f, getattr(self, f, None), state[f]) for f in fields}
        for f in fields:
            self._check_numbers(f, values[f])
        previous = {f: getattr(self, f, None) for f in fields}
        try:
            for f, value in values.items():
                setattr(self, f, value)
        except (TypeError, ValueError, RuntimeError) as error:
            for f, value in previous.items():
                setattr(self, f, value)
            raise DataError(f"{self.name}: state does not fit this tracker: {error}") from None

    def _restored(self, field: str, current: Any, value: Any) -> Any:
        """``value`` as the tracker holds ``field`` (a copy: never shared with the caller); a DataError if it cannot be."""
        if isinstance(current, np.ndarray):
            try:
                array = np.array(value, dtype=current.dtype)
            except (TypeError, ValueError):
                raise DataError(f"{self.name}: state's {field} is not an array of {current.dtype}") from None
            # Fixed sizes come from the task; a first axis that grows (a window of frames) may differ.
            fits = array.shape == current.shape if current.ndim == 1 else array.size == 0 or array.shape[1:] == current.shape[1:]
            if not fits:
                raise DataError(f"{self.name}: state's {field} has shape {array.shape}, expected {current.shape} "
                                f"(a state of another task?)")
            return array
        if isinstance(current, (list, tuple)) and not isinstance(value, (list, tuple)):
            raise DataError(f"{self.name}: state's {field} is {type(value).__name__}, expected a list")
        if isinstance(current, (bool, np.bool_)):
            kind, accepted = bool, (bool, np.bool_)
        elif isinstance(current, (int, np.integer)):
            kind, accepted = int, (int, np.integer)
        elif isinstance(current, (float, np.floating)):
            kind, accepted = float, (int, float, np.integer, np.floating)
        else:
            return deepcopy(value)
        if not isinstance(value, accepted) or (kind is not bool and isinstance(value, (bool, np.bool_))):
            raise DataError(f"{self.name}: state's {field} is {value!r}, expected a {kind.__name__}")
        return kind(value)

    def _check_numbers(self, field: str, value: Any) -> None:
        """A DataError if a restored field's numbers hold a NaN or an infinity, or are negative where they cannot be.

        A damaged snapshot would otherwise be taken, and every later frame refused for what looks
        like a fault of the observation.
        """
        if value is None:
            return  # a field that is not set yet (an unfitted tracker's)
        try:
            numbers = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError, OverflowError):
            return  # not numbers, ragged, or an int beyond a float: the field's own restore has checked it
        if not np.isfinite(numbers).all():
            raise DataError(f"{self.name}: state's {field} holds NaN or infinite values")
        if field in self.nonnegative_fields and (numbers < 0).any():
            raise DataError(f"{self.name}: state's {field} holds negative values")

    def _observation(self, observation: Observation, nan_check: bool = True) -> int | np.ndarray:
        """The observation as an ``int`` action index or a float vector of the task's size, checked.

        ``nan_check=False`` leaves out the test for NaN values of a soft vector's fast path, for a
        tracker whose own arithmetic turns a NaN into an error at no cost.
        """
        if type(observation) is int and 0 <= observation < self._n_actions:
            return observation
        if (
            type(observation) is np.ndarray
            and observation.shape == self._soft_shape
            and observation.dtype.kind in NUMERIC_KINDS
            and (not nan_check or math.isfinite(observation.dot(observation)))
        ):
            return observation
        return self._checked(observation)

    def _checked(self, observation: Any) -> int | np.ndarray:
        """A valid observation as an ``int`` or a float64 vector; else a one-line DataError.

        The error drops its context (``from None``): the rule trackers call this from an ``except``
        clause of their fast path, whose failed test is nothing the user needs to read.
        """
        n = self._n_actions
        if isinstance(observation, (int, np.integer)) and not isinstance(observation, (bool, np.bool_)):
            if 0 <= observation < n:
                return int(observation)
            raise DataError(
                f"{self.name}: observation {int(observation)} is not an action index of task "
                f"{self.task.name!r} (expected 0..{n - 1}; map dataset class ids with Task.action_index)"
            ) from None
        try:
            vector = np.asarray(observation, dtype=np.float64) if isinstance(observation, (list, tuple, np.ndarray)) else None
        except (TypeError, ValueError):
            raise DataError(
                f"{self.name}: soft observation holds values that are not numbers: {observation!r}"
            ) from None
        if vector is None or vector.shape != (n,):
            shape = "a vector of shape " + str(vector.shape) if vector is not None else type(observation).__name__
            raise DataError(
                f"{self.name}: observation is {shape}, expected an action index 0..{n - 1} or "
                f"{n} probabilities (task {self.task.name!r})"
            ) from None
        # Every value, not their dot product, which overflows for values near 1e200.
        if not np.isfinite(vector).all():
            raise DataError(
                f"{self.name}: soft observation holds NaN or infinite values: {vector.tolist()}"
            ) from None
        return vector


def _frames(task, observations: np.ndarray) -> list:
    """A whole trial's observations, checked at once, as per-frame ints or float64 vectors."""
    observations = check_observations(task, observations)
    if observations.ndim == 1:
        return observations.tolist()
    return list(np.asarray(observations, dtype=np.float64))


def _to_plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return [_to_plain(v) for v in value]
    return value
