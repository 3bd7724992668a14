"""The live messages: what a recognizer publishes (:class:`ObsMessage`) and what the service publishes (:class:`StateMessage`).

Both are JSON and both are validated on receipt by pydantic: the service validates every
observation, and stagetrack's own subscribers (replay, the load script, the tests) validate every
state with :func:`parse_state`. The key expressions are

- ``stagetrack/<station>/obs``: observations of one station, one message per frame;
- ``stagetrack/<station>/state``: the station's assembly state (published; also answered to a query);
- ``stagetrack/<station>/alive``: a liveliness token, held while a service serves the station.

A station name is a letter followed by letters, digits and underscores, so that it is one chunk
of a Zenoh key expression and a valid ROS 2 namespace alike.
"""

from __future__ import annotations

import math
from typing import Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, FiniteFloat, StrictInt, ValidationError, model_validator

from stagetrack.errors import DataError
from stagetrack.task import describe_validation_error

SCHEMA_VERSION = 1
PREFIX = "stagetrack"
STATION_PATTERN = r"^[A-Za-z][A-Za-z0-9_]*$"

#: Why a state message was published.
Reason = Literal["change", "frame", "rate", "stale", "resume", "final", "query"]


def obs_key(station: str) -> str:
    """Key expression of a station's observations."""
    return f"{PREFIX}/{station}/obs"


def state_key(station: str) -> str:
    """Key expression of a station's state."""
    return f"{PREFIX}/{station}/state"


def alive_key(station: str) -> str:
    """Key expression of the liveliness token of a served station."""
    return f"{PREFIX}/{station}/alive"


def station_of(key: str) -> str:
    """The station chunk of a ``stagetrack/<station>/...`` key."""
    return key.split("/", 2)[1]


class ObsMessage(BaseModel):
    """One frame of a recognizer's output for one station.

    ``action`` is the recognizer's class id, as in the task's ``actions`` (ids the task does not
    use count as null, as in the benchmarks); ``probs`` a probability vector over the task's
    actions in ascending order of their class ids (null, id 0, first). Exactly one of the two is given. ``frame`` counts
    from 0 within a trial; a new ``trial`` id starts the station's tracker afresh.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    # Strict ints: true, "21" or 2.5 are a sender's mistakes, not class ids or frame numbers.
    timestamp: FiniteFloat = Field(description="capture time of the frame, UNIX seconds")
    frame: StrictInt = Field(ge=0, description="frame number within the trial")
    action: Optional[StrictInt] = Field(default=None, ge=0, description="recognizer class id")
    probs: Optional[list[float]] = Field(default=None, description="probabilities over the task's actions")
    trial: Optional[str] = Field(default=None, max_length=200, description="id of the trial; a change resets")

    @model_validator(mode="after")
    def _one_kind_of_input(self) -> ObsMessage:
        if (self.action is None) == (self.probs is None):
            raise ValueError("give exactly one of 'action' (a class id) and 'probs' (a probability vector)")
        if self.probs is not None and not all(math.isfinite(p) for p in self.probs):
            raise ValueError("'probs' holds NaN or infinite values")
        if self.probs is not None and (min(self.probs, default=0.0) < 0.0 or sum(self.probs) <= 0.0):
            raise ValueError("'probs' must be non-negative with a positive sum")
        return self


class StateMessage(BaseModel):
    """A station's assembly state, as the service publishes it.

    ``step`` indexes the task's steps (0 = before the start, ``n_steps - 1`` = done);
    ``confidence`` is the posterior probability of that step, and the remaining times and
    ``step_starts_s`` are the tracker's :class:`~stagetrack.trackers.base.Estimate` — None where
    the tracker cannot tell. ``frame``, ``obs_timestamp`` and ``action`` describe the latest
    observation taken (None before the first). ``seq`` increases by one per published message of the
    station, across restarts.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    schema_version: Literal[1] = SCHEMA_VERSION
    station: str = Field(pattern=STATION_PATTERN)
    seq: int = Field(ge=0)
    reason: Reason
    timestamp: float = Field(description="publication time, UNIX seconds")
    tracker: str
    task: str
    n_steps: int = Field(ge=3)
    trial: Optional[str] = None
    frame: Optional[int] = None
    frames: int = Field(ge=0, description="observations taken in this trial")
    obs_timestamp: Optional[float] = None
    action: Optional[int] = Field(default=None, description="class id of the latest observation's (most likely) action")
    action_name: Optional[str] = None
    step: int = Field(ge=0)
    step_name: str
    confidence: Optional[float] = None
    step_remaining_s: Optional[float] = None
    task_remaining_s: Optional[float] = None
    step_starts_s: Optional[list[float]] = None
    stale: bool = Field(description="no observation for longer than the service's stale_after_s")


def parse_obs(payload: bytes, where: str) -> ObsMessage:
    """An observation message from JSON bytes; a one-line DataError naming ``where`` and the field."""
    return _parse(ObsMessage, payload, where)


def parse_state(payload: bytes, where: str) -> StateMessage:
    """A state message from JSON bytes; a one-line DataError naming ``where`` and the field."""
    return _parse(StateMessage, payload, where)


def _parse(model: type[BaseModel], payload: bytes, where: str):
    try:
        return model.model_validate_json(payload)
    except ValidationError as error:
        raise DataError(f"{where}: invalid {model.__name__}: {describe_validation_error(error)}") from None
