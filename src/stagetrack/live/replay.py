"""Replay a recorded trial into a live service, frame by frame, at real or accelerated speed.

A recording is a trial and its per-frame observations: a real trial's released recognizer outputs
(:meth:`~stagetrack.datasets.DataFolder.recognizer`) or simulated input, of a real or a synthetic
trial. Each frame becomes one :class:`~stagetrack.live.schema.ObsMessage` on
``stagetrack/<station>/obs``: hard observations as the task's class ids, soft ones as probability
vectors over the task's actions.
"""

from __future__ import annotations

import difflib
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from stagetrack.datasets import open_data
from stagetrack.datasets.synthetic import SYNTHETIC_PREFIX, SyntheticProfile, builtin_profiles, synthetic_trials
from stagetrack.errors import DataError
from stagetrack.live.schema import ObsMessage, obs_key
from stagetrack.observations import SimulatedNoise
from stagetrack.trial import Trial

#: The released recognizer whose outputs a real trial replays by default.
DEFAULT_RECOGNIZER = "stgcn"
#: The noise of a synthetic trial's simulated input by default.
SYNTHETIC_NOISE = 0.1


@dataclass(frozen=True)
class Recording:
    """A trial and the observations to replay: ``(frames,)`` action indices or ``(frames, n_actions)`` probabilities."""

    trial: Trial
    observations: np.ndarray
    source: str

    @property
    def synthetic(self) -> bool:
        """True for a synthetic trial, whose task is a built-in task renamed ``synthetic_<task>``."""
        return self.trial.task.name.startswith(SYNTHETIC_PREFIX)

    @property
    def builtin_task(self) -> str:
        """The name of the built-in task the trial is of (a synthetic trial's without its prefix)."""
        return self.trial.task.name.removeprefix(SYNTHETIC_PREFIX)

    def messages(self) -> Iterator[ObsMessage]:
        """One message per frame, its timestamp left at 0 (set on sending)."""
        task = self.trial.task
        for frame, observation in enumerate(self.observations):
            if np.ndim(observation) == 0:
                yield ObsMessage(timestamp=0.0, frame=frame, action=task.action_ids[int(observation)], trial=self.trial.name)
            else:
                yield ObsMessage(timestamp=0.0, frame=frame, probs=observation.tolist(), trial=self.trial.name)


def recorded_trial(data: Path, trial_name: str, predictions: str | None, soft: bool = False, noise: float | None = None) -> Recording:
    """A real trial of ``data`` with its recognizer outputs (``predictions``) or simulated input at ``noise``."""
    folder = open_data(data)
    trials = {t.name: t for t in folder.trials()}
    if trial_name not in trials:
        # The closest names first: a typo in a long IKEA ASM name, or a folder of the right furniture.
        similar = difflib.get_close_matches(trial_name, trials, n=3, cutoff=0.0)
        raise DataError(f"{data}: no trial {trial_name!r}; the closest: {', '.join(similar)}")
    trial = trials[trial_name]
    if noise is not None:
        return Recording(trial, SimulatedNoise(noise).observations(trial), f"simulated input, noise {noise}")
    outputs = folder.recognizer(predictions or DEFAULT_RECOGNIZER, [trial], soft)
    return Recording(trial, outputs.observations(trial), f"recognizer {outputs.label}")


def synthetic_profile(task: str) -> SyntheticProfile:
    """The synthetic profile of built-in task ``task``; a DataError naming the tasks that have one."""
    profiles = builtin_profiles()
    if task not in profiles:
        raise DataError(f"no synthetic profile for task {task!r}: expected one of {', '.join(sorted(profiles))}")
    return profiles[task]


def synthetic_recording(task: str, seed: int = 0, noise: float = SYNTHETIC_NOISE) -> Recording:
    """A synthetic trial of a built-in task (labelled ``synthetic/...``) with simulated input at ``noise``."""
    trial = synthetic_trials(synthetic_profile(task), 1, seed)[0]
    return Recording(trial, SimulatedNoise(noise, seed).observations(trial), f"synthetic trial, simulated input, noise {noise}")


def replay(
    session, station: str, recording: Recording, speed: float = 1.0, start_frame: int = 0, frames: int | None = None,
    wait_s: float = 10.0,
) -> int:
    """Publish the recording's frames ``start_frame ..`` to the station at ``speed`` × real time (0: no pacing).

    Waits up to ``wait_s`` seconds for a service to subscribe to the station (Zenoh sends nothing
    to a key nobody subscribes to). Each message is stamped with the time it is sent. Returns the
    number of frames sent.
    """
    import zenoh

    publisher = session.declare_publisher(obs_key(station), congestion_control=zenoh.CongestionControl.BLOCK)
    wait_for_subscriber(publisher, wait_s)
    period = 0.0 if speed == 0 else 1.0 / (recording.trial.fps * speed)
    begin = time.monotonic()
    sent = 0
    try:
        for message in recording.messages():
            if message.frame < start_frame:
                continue
            if frames is not None and sent >= frames:
                break
            delay = begin + sent * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            publisher.put(message.model_copy(update={"timestamp": time.time()}).model_dump_json(exclude_none=True))
            sent += 1
    finally:
        publisher.undeclare()
    return sent


def wait_for_subscriber(publisher, timeout_s: float) -> None:
    """Return once a subscriber matches the publisher; a DataError after ``timeout_s`` seconds."""
    deadline = time.monotonic() + timeout_s
    while not publisher.matching_status.matching:
        if time.monotonic() > deadline:
            raise DataError(f"{publisher.key_expr}: no service subscribes after {timeout_s:g} s (check --connect / --listen)")
        time.sleep(0.02)
