"""What trackers are fed: the paper's simulated noisy input, or a recognizer's outputs.

The simulated input (paper §IV-A) is the action of the ground-truth step at every frame; at noise
level ``p`` each frame is, independently with probability ``p``, replaced by a *different* action of
the task's vocabulary, drawn uniformly.
"""

from __future__ import annotations

import hashlib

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
        return observations
    raise DataError(
        f"{source}: expected (frames,) integer action indices or (frames, {task.n_actions}) probabilities "
        f"for task {task.name!r}, got an array of shape {observations.shape} and type {observations.dtype}"
    )


def _stable_hash(text: str) -> int:
    # Python's hash() is salted per process; workers must draw the same noise as the parent.
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")
