"""What trackers are fed: the paper's simulated noisy input, or a recognizer's outputs.

The simulated input (paper §IV-A) is the action of the ground-truth step at every frame; at noise
level ``p`` each frame is, independently with probability ``p``, replaced by a *different* action of
the task's vocabulary, drawn uniformly.

An *input source* (:class:`SimulatedNoise`, :class:`RecognizerOutputs`) gives the observations of
any trial under one input condition of a benchmark. Test trials are scored on it; a tracker that
learns how its input errs (:meth:`stagetrack.trackers.base.Tracker.fit`) reads the same source on
its training and validation trials.
"""

from __future__ import annotations

import hashlib
from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from stagetrack.errors import DataError
from stagetrack.task import Task
from stagetrack.trial import Trial


def add_noise(actions: np.ndarray, n_actions: int, level: float, rng: np.random.Generator) -> np.ndarray:
    """Replace each frame, with probability ``level``, by another action drawn uniformly."""
    if not 0.0 <= level <= 1.0:
        raise DataError(f"noise level must lie in [0, 1], got {level}")
    actions = np.asarray(actions, dtype=np.int64)
    flip = rng.random(len(actions)) < level
    # An offset in 1..n-1 modulo n is a uniform draw among the other actions.
    offsets = rng.integers(1, n_actions, size=len(actions))
    return np.where(flip, (actions + offsets) % n_actions, actions)


def simulated_input(trial: Trial, level: float, seed: int) -> np.ndarray:
    """The paper's simulated recognizer: the ideal actions with noise at ``level``, seeded per trial."""
    rng = np.random.default_rng([seed, _stable_hash(trial.name)])
    return add_noise(trial.ideal_actions, trial.task.n_actions, level, rng)


def check_frames(trial: Trial, observations: np.ndarray, source: str) -> np.ndarray:
    """The observations, if there is exactly one per frame of the trial; else a clear error."""
    if len(observations) != trial.n_frames:
        raise DataError(
            f"{source}: {len(observations)} frames of predictions for {trial.name!r}, "
            f"but its ground truth ({trial.source or 'trial'}) has {trial.n_frames}"
        )
    return observations


def check_observations(task: Task, observations: np.ndarray, source: str = "observations") -> np.ndarray:
    """A whole trial's observations if they fit the task: (frames,) action indices or (frames, n_actions) probabilities."""
    observations = np.asarray(observations)
    if observations.ndim == 1 and np.issubdtype(observations.dtype, np.integer):
        if len(observations) and (observations.min() < 0 or observations.max() >= task.n_actions):
            raise DataError(
                f"{source}: action indices must lie in 0..{task.n_actions - 1} for task {task.name!r}, "
                f"found {observations.min()}..{observations.max()}"
            )
        return observations
    if observations.ndim == 2 and observations.shape[1] == task.n_actions:
        if not np.isfinite(observations).all():
            row = int(np.flatnonzero(~np.isfinite(observations).all(axis=1))[0])
            raise DataError(f"{source}: probabilities of frame {row} hold NaN or infinite values")
        return observations
    raise DataError(
        f"{source}: expected (frames,) integer action indices or (frames, {task.n_actions}) probabilities "
        f"for task {task.name!r}, got an array of shape {observations.shape} and type {observations.dtype}"
    )


def _stable_hash(text: str) -> int:
    # Python's hash() is salted per process; workers must draw the same noise as the parent.
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def noise_label(level: float) -> str:
    """A noise level as the paper prints it ("0.0", "0.3"), with more digits only where needed."""
    return f"{level:.1f}" if float(f"{level:.1f}") == level else f"{level:g}"


class InputSource(Protocol):
    """The observations of any trial under one input condition."""

    #: The condition's name in tables ("0.3", "stgcn").
    label: str
    #: True when observations are probability vectors.
    soft: bool

    @property
    def key(self) -> Hashable:
        """What identifies the input process, leaving out the seed of its random draws."""

    def covers(self, trial: Trial) -> bool:
        """True when the source has observations of ``trial``."""

    def observations(self, trial: Trial) -> np.ndarray:
        """The trial's observations: (frames,) action indices or (frames, n_actions) probabilities."""


@dataclass(frozen=True)
class SimulatedNoise:
    """The paper's simulated recognizer at one noise level and noise seed (hard input)."""

    level: float
    seed: int = 0
    soft: bool = field(default=False, init=False)

    @property
    def label(self) -> str:
        """The noise level as the paper prints it."""
        return noise_label(self.level)

    @property
    def key(self) -> Hashable:
        """The noise level: every seed draws from the same process."""
        return ("noise", self.level)

    def covers(self, trial: Trial) -> bool:
        """Every trial can be given simulated input."""
        return True

    def observations(self, trial: Trial) -> np.ndarray:
        """The ideal actions with noise at ``level``, seeded by (seed, trial name)."""
        return simulated_input(trial, self.level, self.seed)


@dataclass(frozen=True, eq=False)
class RecognizerOutputs:
    """A recognizer's per-frame outputs, by trial name: top-1 action indices or probabilities.

    ``outside`` records, for probabilities, what was done with the classes outside the task
    (:meth:`stagetrack.task.Task.action_probabilities`).
    """

    name: str
    outputs: Mapping[str, np.ndarray] = field(repr=False)
    soft: bool = False
    outside: str = "drop"

    @property
    def label(self) -> str:
        """The recognizer's name, marked when its probabilities are used (and how, if not the default)."""
        if not self.soft:
            return self.name
        return f"{self.name} (soft)" if self.outside == "drop" else f"{self.name} (soft, outside classes as null)"

    @property
    def key(self) -> Hashable:
        """The recognizer and the kind of its outputs."""
        return ("recognizer", self.name, self.soft) + ((self.outside,) if self.soft else ())

    def covers(self, trial: Trial) -> bool:
        """True when the recognizer's files hold the trial."""
        return trial.name in self.outputs

    def observations(self, trial: Trial) -> np.ndarray:
        """The recognizer's outputs for ``trial``; a DataError when it has none."""
        if trial.name not in self.outputs:
            raise DataError(f"recognizer {self.name!r}: no outputs for trial {trial.name!r}")
        return self.outputs[trial.name]
