"""The paper's chained action LSTM (§III, "LSTM Action Model"): one generic network, chained along the steps."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from stagetrack.durations import FittedTask, fit_durations
from stagetrack.nn.networks import RecurrentNet
from stagetrack.trackers.neural import NeuralTracker
from stagetrack.nn.training import masked_binary_cross_entropy
from stagetrack.nn.windows import Series, Windows, window_frames
from stagetrack.observations import add_noise
from stagetrack.splits import trials_by_task
from stagetrack.trial import Trial

#: Inputs per step instance: action observed, log1p mean and std duration, previous instance's
#: P(started) and P(completed).
N_INPUTS = 5
#: Outputs per step instance: P(started), P(completed).
N_OUTPUTS = 2
THRESHOLD = 0.5

# Networks trained in this process, by (training trials, training parameters): the network is
# generic, so the trackers of every task of one benchmark split share one training.
_TRAINED: dict[tuple, tuple[dict[str, torch.Tensor], list[float]]] = {}


class ActionLSTM(NeuralTracker):
    """One generic network, instantiated for every step of the task and chained along the sequence.

    Instance ``i`` (step ``i`` of the task, the null steps at both ends included) sees at each
    frame: whether step ``i``'s action is observed (1/0 for a hard observation, its probability
    for a soft one), the mean and std duration of step ``i`` as ``log1p(seconds)`` (durations
    range from under a second to minutes; the log keeps them near the unit range), and the previous
    instance's P(started) and P(completed). It outputs P(step ``i`` started) and P(step ``i``
    completed); the targets are ``gt_step >= i`` and ``gt_step > i``. The first instance's
    "previous" is a virtual instance that is started and completed.

    **One-frame lag.** The paper chains the instances within a frame: instance ``i`` reads what
    instance ``i - 1`` outputs at the same frame, which takes ``S`` sequential network calls per
    frame. Here instance ``i`` reads instance ``i - 1``'s outputs of the *previous* frame, so all
    ``S`` instances run as one batch of ``S`` in a single LSTM step per frame. Training matches:
    the previous-instance inputs are the ground-truth targets of instance ``i - 1`` one frame
    earlier (teacher forcing). Before the first frame the trial is taken to be in step 0.

    Read-out (paper): threshold both outputs at 0.5; the current step is the last instance
    started but not completed, else the one after the last completed (clipped to the last step).
    Prefer the stream inference: a 5 s window cannot hold which instances have completed, and in
    window mode the chain runs ahead to the end within a few windows.

    Training (paper): every instance of every training trial of every task given to :meth:`fit`,
    each with the durations of its own task fitted on the given trials of that task; ideal input
    with a fraction ``noise`` of frames replaced (drawn once per fit); ``window_s`` windows every
    ``stride_s``; binary cross-entropy; Adam. The trained network is memoised in the process on
    (training trials, training parameters). At inference the durations come from ``fitted``.

    Learned attributes: ``model_``, ``history_`` (training loss per epoch), ``train_names_``,
    ``validation_`` (frame accuracy on validation trials of this task, if given).
    """

    name = "action-lstm"
    state_fields = (*NeuralTracker.state_fields, "previous")

    def __init__(
        self,
        fitted: FittedTask,
        hidden: int = 50,
        layers: int = 2,
        fc: int = 50,
        window_s: float = 5.0,
        stride_s: float = 1.0,
        noise: float = 0.2,
        epochs: int = 2,
        batch_size: int = 128,
        lr: float = 1e-4,
        inference: str = "stream",
        random_state: int = 0,
    ) -> None:
        super().__init__(
            fitted,
            hidden=hidden,
            layers=layers,
            fc=fc,
            window_s=window_s,
            stride_s=stride_s,
            noise=noise,
            epochs=epochs,
            batch_size=batch_size,
            lr=lr,
            inference=inference,
            random_state=random_state,
        )
        # Row a: which instances have action a.
        self._observed_by_action = np.eye(self.task.n_actions, dtype=np.float32)[:, self.task.step_actions]
        self._x_view[:, 1:3] = duration_features(fitted)
        self._x_view[0, 3:] = 1.0  # the virtual instance before the first: started and completed

    @property
    def n_inputs(self) -> int:
        """Inputs per instance: see :data:`N_INPUTS`."""
        return N_INPUTS

    @property
    def n_outputs(self) -> int:
        """P(started) and P(completed) per instance."""
        return N_OUTPUTS

    @property
    def n_streams(self) -> int:
        """One instance per step of the task."""
        return self.task.n_steps

    def training_trials(self, trials: Sequence[Trial]) -> list[Trial]:
        """All trials, of every task: the network is generic."""
        return list(trials)

    def reset(self) -> None:
        """Start a new trial: zero hidden state, empty window, the trial in step 0."""
        super().reset()
        self._previous = initial_outputs(self.n_streams)

    @property
    def previous(self) -> list:
        """Every instance's P(started) and P(completed) at the previous frame."""
        return self._previous.tolist()

    @previous.setter
    def previous(self, value: list) -> None:
        self._previous = np.asarray(value, dtype=np.float32).reshape(self.n_streams, N_OUTPUTS)

    def _train(self, trials: list[Trial]) -> tuple[RecurrentNet, list[float]]:
        key = (tuple((t.task.name, t.name) for t in trials), tuple(sorted(self.training_params().items())))
        if key not in _TRAINED:
            net, history = self._train_on(self._windows(trials), masked_binary_cross_entropy)
            _TRAINED[key] = ({k: v.clone() for k, v in net.state_dict().items()}, history)
        weights, history = _TRAINED[key]
        net = RecurrentNet(N_INPUTS, N_OUTPUTS, hidden=self.hidden, layers=self.layers, fc=self.fc)
        net.load_state_dict(weights)
        return net, list(history)

    def _windows(self, trials: list[Trial]) -> Windows:
        rng = np.random.default_rng(self.random_state)
        durations = {name: fit_durations(group[0].task, group) for name, group in trials_by_task(trials).items()}
        series = []
        for trial in trials:
            noisy = add_noise(trial.ideal_actions, trial.task.n_actions, self.noise, rng)
            inputs, targets = training_sequences(trial, durations[trial.task.name], noisy)
            window, stride = window_frames(self.window_s, trial.fps), window_frames(self.stride_s, trial.fps)
            series += [Series(inputs[:, i], targets[:, i], window, stride) for i in range(trial.task.n_steps)]
        return Windows.cut(series)

    def _features(self, observation: int | np.ndarray) -> torch.Tensor:
        if isinstance(observation, int):
            self._x_view[:, 0] = self._observed_by_action[observation]
        else:
            self._x_view[:, 0] = observation[self.task.step_actions]
        self._x_view[1:, 3:] = self._previous[:-1]
        return self._x

    def _step_from(self, logits: torch.Tensor) -> int:
        self._previous = torch.sigmoid(logits).numpy()
        marked = self._previous > THRESHOLD
        return chain_step(marked[:, 0], marked[:, 1])


def forget_trained_networks() -> None:
    """Drop the networks memoised in this process, so that the next fit trains afresh."""
    _TRAINED.clear()


def duration_features(fitted: FittedTask) -> np.ndarray:
    """``(n_steps, 2)``: ``log1p`` of each step's mean and std duration in seconds."""
    return np.log1p(np.stack([fitted.mean_s, fitted.std_s], axis=1)).astype(np.float32)


def instance_targets(steps: np.ndarray, instances: np.ndarray) -> np.ndarray:
    """``(frames, len(instances), 2)``: whether each step instance has started / completed at each frame."""
    steps = np.asarray(steps)[:, None]
    return np.stack([steps >= instances, steps > instances], axis=-1).astype(np.float32)


def initial_outputs(n_steps: int) -> np.ndarray:
    """The outputs taken to precede the first frame: the trial is in step 0."""
    return instance_targets(np.zeros(1, dtype=np.int64), np.arange(n_steps))[0]


def training_sequences(trial: Trial, fitted: FittedTask, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inputs ``(frames, n_steps, 5)`` and targets ``(frames, n_steps, 2)`` of every instance of a trial.

    ``observed`` are the trial's (noisy) action indices. The previous-instance inputs are the
    ground truth of instance ``i - 1`` one frame earlier; instance -1 is the virtual one, always
    started and completed.
    """
    n_steps = trial.task.n_steps
    earlier = np.concatenate([[0], trial.steps[:-1]])
    inputs = np.concatenate(
        [
            (observed[:, None] == trial.task.step_actions[None, :]).astype(np.float32)[..., None],
            np.broadcast_to(duration_features(fitted), (trial.n_frames, n_steps, 2)),
            instance_targets(earlier, np.arange(-1, n_steps - 1)),
        ],
        axis=-1,
    )
    return inputs, instance_targets(trial.steps, np.arange(n_steps))


def chain_step(started: np.ndarray, completed: np.ndarray) -> int:
    """The last instance started but not completed; else the one after the last completed; else 0."""
    active = np.flatnonzero(started & ~completed)
    if active.size:
        return int(active[-1])
    done = np.flatnonzero(completed)
    return min(int(done[-1]) + 1, len(started) - 1) if done.size else 0
