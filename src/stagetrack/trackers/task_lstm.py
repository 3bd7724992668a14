"""The paper's task LSTM (§III, "LSTM Task Model"): one network per task, actions in, step out."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from stagetrack.durations import FittedTask
from stagetrack.errors import DataError
from stagetrack.nn.networks import RecurrentNet
from stagetrack.trackers.neural import NeuralTracker
from stagetrack.nn.training import masked_cross_entropy
from stagetrack.nn.windows import Series, Windows, window_frames
from stagetrack.observations import add_noise
from stagetrack.trial import Trial


class TaskLSTM(NeuralTracker):
    """A network trained on one task's trials that maps the action at each frame to the current step.

    Input: the one-hot action of the frame (or a probability vector of the same size); 2 LSTM
    layers of ``hidden`` units, a ReLU layer of ``fc`` units, logits over the task's steps; the
    estimate is the most likely step. Training (paper): every training trial of the task, its ideal
    input (the action of its ground-truth step) with a fraction ``noise`` of frames replaced by
    another action (drawn once per fit), cut into ``window_s`` windows every ``stride_s``;
    cross-entropy against the ground-truth step at every frame; Adam. See
    :mod:`stagetrack.trackers.neural` for the inference modes. Parameters and their defaults (the
    paper's: 2 × 50 LSTM units, FC 50, 5 s windows every 1 s, 20 % noise, 15 epochs, batch 128,
    Adam lr 0.001) are those of :class:`~stagetrack.trackers.neural.NeuralTracker`.

    Learned attributes: ``model_`` (the network), ``history_`` (training loss per epoch),
    ``train_names_``, ``validation_`` (frame accuracy on validation trials, if given).
    """

    name = "task-lstm"

    @property
    def n_inputs(self) -> int:
        """One input per action of the task."""
        return self.task.n_actions

    @property
    def n_outputs(self) -> int:
        """One logit per step of the task."""
        return self.task.n_steps

    @property
    def n_streams(self) -> int:
        """One sequence: the trial."""
        return 1

    def training_trials(self, trials: Sequence[Trial]) -> list[Trial]:
        """The trials of this tracker's task."""
        return [t for t in trials if t.task.name == self.task.name]

    def _train(self, trials: list[Trial]) -> tuple[RecurrentNet, list[float]]:
        rng = np.random.default_rng(self.random_state)
        identity = np.eye(self.n_inputs, dtype=np.float32)
        series = [
            Series(
                inputs=identity[add_noise(t.ideal_actions, self.n_inputs, self.noise, rng)],
                targets=t.steps,
                window=window_frames(self.window_s, t.fps),
                stride=window_frames(self.stride_s, t.fps),
            )
            for t in trials
        ]
        return self._train_on(Windows.cut(series), masked_cross_entropy)

    def _features(self, observation: int | np.ndarray) -> torch.Tensor:
        if isinstance(observation, int):
            self._x_view.fill(0.0)
            self._x_view[0, observation] = 1.0
        else:
            self._x_view[0] = observation
        return self._x

    def _step_from(self, logits: torch.Tensor) -> int:
        return int(logits.argmax())

    @classmethod
    def _check_compatible(cls, checkpoint: dict, fitted: FittedTask, path: Path) -> None:
        task = fitted.task
        for field, expected in (("task", task.name), ("n_steps", task.n_steps), ("n_actions", task.n_actions)):
            if checkpoint.get(field) != expected:
                raise DataError(
                    f"{path}: checkpoint field {field!r} is {checkpoint.get(field)!r}, "
                    f"expected {expected!r}: a task LSTM serves only the task it was trained on"
                )
