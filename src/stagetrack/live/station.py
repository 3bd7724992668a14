"""One station of a live service: its tracker, the order of its frames, its counters and its snapshot.

No transport here: :class:`Station` turns observation messages into state messages, and the
service (:mod:`stagetrack.live.service`) moves them over Zenoh. The tracker is any
:class:`~stagetrack.trackers.base.Tracker`, fed through ``update`` one frame at a time exactly as
in the benchmarks.
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections import Counter, deque
from pathlib import Path
from typing import Annotated, Any, Optional

import numpy as np
from pydantic import BaseModel, Field, FiniteFloat, StrictInt, StrictStr, ValidationError

from stagetrack.errors import DataError
from stagetrack.live.schema import ObsMessage, Reason, StateMessage
from stagetrack.task import describe_validation_error
from stagetrack.trackers.base import Tracker

SNAPSHOT_FORMAT = 1
#: Seconds of input actions a station remembers for the dashboard.
RECENT_S = 10.0
#: The largest step a trial's frame number may make: a day of frames. A larger one is a corrupt
#: number, and taken it would make every later frame of the trial look out of order.
MAX_FRAME_JUMP_S = 24 * 3600.0


class LateFrame(DataError):
    """A frame at or before the station's latest: counted as ``kind`` (duplicate, out_of_order) and dropped."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


class Station:
    """The live state of one station; every public method is thread-safe.

    Frames must arrive in increasing order within a trial: a frame equal to the latest one is
    counted as ``duplicate``, an earlier one as ``out_of_order``; both are dropped, since a causal
    tracker cannot take a frame back. A gap is counted in ``missed_frames`` and the next frame is
    taken as it comes. A message with a new ``trial`` id resets the tracker.
    """

    def __init__(self, name: str, tracker: Tracker, publish_every_frame: bool = False) -> None:
        self.name = name
        self.tracker = tracker
        self.task = tracker.task
        self.publish_every_frame = publish_every_frame
        # Class ids the task does not use are null, as Task.action_index maps them in the benchmarks.
        self._action_index = {action_id: i for i, action_id in enumerate(self.task.action_ids)}
        self.counts: Counter[str] = Counter()
        # Reentrant: the service holds it around observe() and the publication that follows.
        self.lock = threading.RLock()
        self.seq = 0
        self.recent: deque[int] = deque(maxlen=max(1, int(RECENT_S * self.task.fps)))
        self.last_received = time.monotonic()
        self.stale = False
        self.dirty = False
        self._start_trial(None)

    def _start_trial(self, trial: str | None) -> None:
        self.tracker.reset()
        self.trial = trial
        self.frame: int | None = None
        self.frames = 0
        self.obs_timestamp: float | None = None
        self.action: int | None = None
        self.recent.clear()
        # The first frame of a trial, or after a resume, is always published.
        self._announce = True

    # -- input ------------------------------------------------------------------------------------

    def observe(self, message: ObsMessage) -> StateMessage | None:
        """Feed one observation; the state to publish, or None when there is nothing new to say.

        Raises :class:`LateFrame` for a frame at or before the latest (counted by its kind), and
        :class:`DataError` for an observation the task cannot take (counted as ``invalid``); the
        station's state is then unchanged, but for the first frame of a new trial that the tracker
        itself rejects (a vector its model cannot read): the new trial has begun.
        """
        with self.lock:
            self.counts["received"] += 1
            self.last_received = time.monotonic()
            # Checked first: a vector of the wrong length must not end the running trial.
            observation, action = self._observation(message)
            if message.trial != self.trial:
                self._start_trial(message.trial)
            if self.frame is not None and message.frame <= self.frame:
                kind = "duplicate" if message.frame == self.frame else "out_of_order"
                self.counts[kind] += 1
                raise LateFrame(kind, f"station {self.name}: frame {message.frame} is not after the latest, frame {self.frame}; dropped")
            if self.frame is not None and (message.frame - self.frame) / self.task.fps > MAX_FRAME_JUMP_S:
                self.counts["invalid"] += 1
                raise DataError(
                    f"station {self.name}: frame {message.frame} is more than a day of frames after frame {self.frame} "
                    f"at {self.task.fps:g} fps (expected frame numbers that count up)"
                )
            previous = self.tracker.step_
            try:
                self.tracker.update(observation)
            except DataError:
                self.counts["invalid"] += 1
                raise
            if message.action is not None and message.action not in self._action_index:
                # Taken as null, as the benchmarks take it, but counted: a recognizer may be on another vocabulary.
                self.counts["outside_task"] += 1
            if self.frame is not None:
                self.counts["missed_frames"] += message.frame - self.frame - 1
            self.frame, self.obs_timestamp, self.action = message.frame, message.timestamp, action
            self.frames += 1
            self.counts["processed"] += 1
            self.recent.append(action)
            self.dirty = True
            was_stale, self.stale = self.stale, False
            if self.publish_every_frame:
                return self._publish("frame")
            if self.tracker.step_ != previous or self._announce or was_stale:
                self._announce = False
                return self._publish("change")
            return None

    def _observation(self, message: ObsMessage) -> tuple[int | np.ndarray, int]:
        """The tracker's observation and the action index it stands for (a vector's most probable)."""
        if message.action is not None:
            action = self._action_index.get(message.action, 0)
            return action, action
        probs = np.asarray(message.probs, dtype=np.float64)
        if probs.shape != (self.task.n_actions,):
            self.counts["invalid"] += 1
            raise DataError(
                f"station {self.name}: 'probs' has {probs.size} values, expected {self.task.n_actions} "
                f"(one per action of task {self.task.name!r}, null first)"
            )
        return probs, int(probs.argmax())

    # -- output -----------------------------------------------------------------------------------

    def _publish(self, reason: Reason) -> StateMessage:
        self.seq += 1
        return self._state(reason)

    def _state(self, reason: Reason) -> StateMessage:
        estimate = self.tracker.estimate()
        action = None if self.action is None else self.task.action_ids[self.action]
        return StateMessage(
            station=self.name,
            seq=self.seq,
            reason=reason,
            timestamp=time.time(),
            tracker=self.tracker.name,
            task=self.task.name,
            n_steps=self.task.n_steps,
            trial=self.trial,
            frame=self.frame,
            frames=self.frames,
            obs_timestamp=self.obs_timestamp,
            action=action,
            action_name=None if self.action is None else self.task.action_names[self.action],
            step=estimate.step,
            step_name=self.task.step_name(estimate.step),
            confidence=estimate.confidence,
            step_remaining_s=estimate.step_remaining_s,
            task_remaining_s=estimate.task_remaining_s,
            step_starts_s=None if estimate.step_starts_s is None else list(estimate.step_starts_s),
            stale=self.stale,
        )

    def publish(self, reason: Reason) -> StateMessage:
        """The current state as a new message (its own sequence number)."""
        with self.lock:
            return self._publish(reason)

    def current(self) -> StateMessage:
        """The current state, for a query: the sequence number of the latest published message."""
        with self.lock:
            return self._state("query")

    def waiting(self) -> bool:
        """True while the station has had no input at all: not yet a message, nor a frame resumed from a snapshot."""
        with self.lock:
            return self.counts["received"] == 0 and self.frame is None

    def check_stale(self, after_s: float) -> StateMessage | None:
        """Mark the station stale when it has been silent for ``after_s`` seconds; the message to publish then."""
        with self.lock:
            if self.stale or time.monotonic() - self.last_received < after_s:
                return None
            self.stale = True
            return self._publish("stale")

    def recent_actions(self) -> list[list]:
        """The input actions of the last seconds as runs: ``[action name, frames]``, oldest first."""
        with self.lock:
            actions = list(self.recent)
        runs: list[list] = []
        for action in actions:
            if runs and runs[-1][0] == action:
                runs[-1][1] += 1
            else:
                runs.append([action, 1])
        return [[self.task.action_names[a], n] for a, n in runs]

    # -- snapshots --------------------------------------------------------------------------------

    def snapshot(self) -> dict[str, Any]:
        """Everything needed to resume the station, as JSON values (the tracker's :meth:`get_state` included)."""
        with self.lock:
            self.dirty = False
            return {
                "format": SNAPSHOT_FORMAT,
                "station": self.name,
                "tracker": self.tracker.name,
                "task": self.task.name,
                "seq": self.seq,
                "trial": self.trial,
                "frame": self.frame,
                "frames": self.frames,
                "obs_timestamp": self.obs_timestamp,
                "action": self.action,
                "tracker_state": self.tracker.get_state(),
            }

    def restore(self, snapshot: dict[str, Any], where: str) -> None:
        """Resume from :meth:`snapshot`'s output; a DataError naming ``where`` if it is of another station or tracker."""
        for field, expected in (
            ("format", SNAPSHOT_FORMAT), ("station", self.name), ("tracker", self.tracker.name), ("task", self.task.name)
        ):
            if snapshot.get(field) != expected:
                raise DataError(f"{where}: snapshot field {field!r} is {snapshot.get(field)!r}, expected {expected!r}")
        try:
            fields = _SnapshotFields.model_validate(snapshot)
        except ValidationError as error:
            raise DataError(f"{where}: snapshot {describe_validation_error(error)}") from None
        if fields.action is not None and fields.action >= self.task.n_actions:
            raise DataError(f"{where}: snapshot field 'action' is {fields.action}, expected 0..{self.task.n_actions - 1}")
        with self.lock:
            try:
                self.tracker.set_state(fields.tracker_state)
            except DataError as error:
                # set_state checks the whole state and changes nothing when it refuses it.
                raise DataError(f"{where}: snapshot tracker_state: {error}") from None
            self.seq, self.trial, self.frame = fields.seq, fields.trial, fields.frame
            self.frames, self.obs_timestamp, self.action = fields.frames, fields.obs_timestamp, fields.action
            self._announce = True


class _SnapshotFields(BaseModel):
    """The station's fields of a snapshot, checked before any is restored (a hand-edited or damaged file)."""

    seq: StrictInt = Field(ge=0)
    trial: Optional[StrictStr]
    frame: Optional[Annotated[StrictInt, Field(ge=0)]]
    frames: StrictInt = Field(ge=0)
    obs_timestamp: Optional[FiniteFloat]
    action: Optional[Annotated[StrictInt, Field(ge=0)]]
    tracker_state: dict[str, Any]


def write_snapshot(path: Path, snapshot: dict[str, Any]) -> None:
    """Write atomically, so that a crash never leaves half a snapshot."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(snapshot))
    os.replace(tmp, path)


def read_snapshot(path: Path) -> dict[str, Any]:
    """A snapshot written by :func:`write_snapshot`; a DataError for an unreadable one."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise DataError(f"{path}: cannot read station snapshot ({error})") from error
