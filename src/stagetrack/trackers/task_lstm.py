"""The paper's task LSTM (§III, "LSTM Task Model"): one network per task, actions in, step out."""

from __future__ import annotations

import numpy as np
import torch

from stagetrack.nn.training import masked_cross_entropy
from stagetrack.nn.windows import Series
from stagetrack.observations import add_noise
from stagetrack.trackers.neural import PerTaskNetwork, WindowedTracker
from stagetrack.trial import Trial


class TaskLSTM(WindowedTracker, PerTaskNetwork):
    """A network trained on one task's trials that maps the action at each frame to the current step.

    Input: the one-hot action of the frame (or a probability vector of the same size); 2 LSTM
    layers of ``hidden`` units, a ReLU layer of ``fc`` units, logits over the task's steps; the
    estimate is the most likely step. Training (paper): every training trial of the task, its ideal
    input (the action of its ground-truth step) with a fraction ``noise`` of frames replaced by
    another action (redrawn every epoch), cut into ``window_s`` windows every ``stride_s``;
    cross-entropy against the ground-truth step at every frame; Adam. See
    :mod:`stagetrack.trackers.neural` for the inference modes and the budget. Parameters and their
    defaults (the paper's: 2 × 50 LSTM units, FC 50, 5 s windows every 1 s, 20 % noise, 15 epochs,
    batch 128, Adam lr 0.001) are those of :class:`~stagetrack.trackers.neural.WindowedTracker`.
    """

    name = "task-lstm"

    loss = staticmethod(masked_cross_entropy)

    def _epoch_series(self, trials: list[Trial], rng: np.random.Generator) -> list[Series]:
        """Every trial: its noisy one-hot ideal actions against its steps."""
        identity = np.eye(self.n_inputs, dtype=np.float32)
        return [
            Series(identity[add_noise(t.ideal_actions, self.n_inputs, self.noise, rng)], t.steps, *self._window_frames(t))
            for t in trials
        ]

    def _features(self, observation: int | np.ndarray) -> torch.Tensor:
        if isinstance(observation, int):
            self._x_view.fill(0.0)
            self._x_view[0, observation] = 1.0
        else:
            self._x_view[0] = observation
        return self._x

    def _step_from(self, logits: torch.Tensor) -> int:
        return int(logits.argmax())
