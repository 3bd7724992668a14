"""The paper's chained action LSTM (§III, "LSTM Action Model"): one generic network, chained along the steps."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from stagetrack.durations import FittedTask, fit_durations
from stagetrack.errors import NON_NEGATIVE, check_ranges
from stagetrack.nn.networks import RecurrentNet
from stagetrack.nn.training import Training, masked_binary_cross_entropy
from stagetrack.nn.windows import Series
from stagetrack.observations import InputSource, add_noise
from stagetrack.splits import trials_by_task
from stagetrack.task import Task
from stagetrack.trackers.neural import WindowedTracker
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


class ActionLSTM(WindowedTracker):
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
    ``S`` instances run as one batch of ``S`` in a single LSTM step per frame. Before the first
    frame the trial is taken to be in step 0.

    **No copy in training.** Training feeds instance ``i`` the ground truth of instance ``i - 1``
    at the previous frame (teacher forcing), but shown early: moved forward by a random lead, drawn
    per instance, trial and epoch, of up to the whole duration of step ``i - 1`` in that trial.
    Fed the exact ground truth, the input "instance ``i - 1`` completed at the previous frame"
    *is* instance ``i``'s own "started" target one frame earlier, a copy that the network learns
    instead of its action, and at inference a chain that copies advances on its predecessor alone
    (a lead of up to 1 s was not enough: the chain then advanced an instance a second). With a
    lead as long as the predecessor, the start of step ``i`` must be found in its own action, and
    a predecessor that completes too early, as predictions at inference may, does not start it.
    And every epoch each training trial begins with a wait of null of random length, up to
    ``wait_s`` seconds: the recorded trials start within seconds, and a chain that never saw a long
    wait completed its first instance on a timer and ran ahead while nothing happened.

    Read-out (paper): threshold both outputs at 0.5; the current step is the last instance
    started but not completed, else the one after the last completed (clipped to the last step).
    Prefer the stream inference: a 5 s window cannot hold which instances have completed.

    Training (paper): every instance of every training trial of every task given to :meth:`fit`,
    each with the durations of its own task fitted on the given trials of that task; ideal input
    with a fraction ``noise`` of frames replaced (redrawn every epoch); ``window_s`` windows every
    ``stride_s`` (or carried chunks, see :class:`~stagetrack.trackers.neural.WindowedTracker`);
    binary cross-entropy; Adam; ``epochs`` epochs and at least ``min_steps`` steps.
    The trained network is memoised in the process on (training trials, training parameters). At
    inference the durations come from ``fitted``.
    """

    name = "action-lstm"
    state_fields = (*WindowedTracker.state_fields, "previous")
    param_ranges = {**WindowedTracker.param_ranges, "wait_s": NON_NEGATIVE}
    training_modules = (*WindowedTracker.training_modules, "stagetrack.durations", "stagetrack.splits")

    def __init__(
        self,
        fitted: FittedTask,
        hidden: int = 50,
        layers: int = 2,
        fc: int = 50,
        window_s: float = 5.0,
        stride_s: float = 1.0,
        window_state: str = "stream",
        wait_s: float = 60.0,
        noise: float = 0.2,
        epochs: int = 2,
        min_steps: int = 2000,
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
            window_state=window_state,
            noise=noise,
            epochs=epochs,
            min_steps=min_steps,
            batch_size=batch_size,
            lr=lr,
            inference=inference,
            random_state=random_state,
        )
        self.wait_s = wait_s
        check_ranges(self.name, vars(self), self.param_ranges)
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

    loss = staticmethod(masked_binary_cross_entropy)

    def _train(self, trials: list[Trial], validation: Sequence[Trial], source: InputSource | None) -> Training:
        key = (tuple((t.task.name, t.name) for t in trials), tuple(sorted(self.training_params().items())))
        if key not in _TRAINED:
            training = super()._train(trials, validation, source)
            _TRAINED[key] = ({k: v.clone() for k, v in training.net.state_dict().items()}, training)
        weights, training = _TRAINED[key]
        net = RecurrentNet(N_INPUTS, N_OUTPUTS, hidden=self.hidden, layers=self.layers, fc=self.fc)
        net.load_state_dict(weights)
        return Training(net, list(training.history), training.steps, seconds=training.seconds)

    def _epoch_series(self, trials: list[Trial], rng: np.random.Generator) -> list[Series]:
        """Every instance of every trial, with its task's durations fitted on the given trials of that task."""
        fitted = {name: fit_durations(group[0].task, group) for name, group in trials_by_task(trials).items()}
        series = []
        for trial in trials:
            task = trial.task
            wait = np.zeros(rng.integers(0, round(self.wait_s * trial.fps) + 1), np.int64)
            steps = np.concatenate([wait, trial.steps])
            noisy = add_noise(task.step_actions[steps], task.n_actions, self.noise, rng)
            inputs = instance_inputs(task, steps, fitted[task.name], noisy, predecessor_leads(task, steps, rng))
            targets = instance_targets(steps, np.arange(task.n_steps))
            window = self._window_frames(trial)
            series += [Series(inputs[:, i], targets[:, i], *window) for i in range(task.n_steps)]
        return series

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


def predecessor_leads(task: Task, steps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Per instance, a lead in frames drawn uniformly up to the frames of the step before it (0 for the first)."""
    frames = np.bincount(steps, minlength=task.n_steps)
    return np.concatenate([[0], rng.integers(0, frames[:-1] + 1)])


def instance_inputs(task: Task, steps: np.ndarray, fitted: FittedTask, observed: np.ndarray, lead: np.ndarray) -> np.ndarray:
    """Training inputs ``(frames, n_steps, 5)`` of every instance of a trial with per-frame ``steps``.

    ``observed`` are the trial's (noisy) action indices. The previous-instance inputs of instance
    ``i`` are the ground truth of instance ``i - 1`` at the previous frame, ``lead[i]`` frames early
    (before the first frame the trial is in step 0; instance -1 is the virtual one, always started
    and completed).
    """
    n_steps, n = task.n_steps, len(steps)
    earlier = np.concatenate([np.zeros(1, np.int64), steps[:-1]])
    frames = np.minimum(np.arange(n)[:, None] + np.asarray(lead)[None, :], n - 1)
    # The step that instance i is shown as the previous frame's, and whether instance i - 1 had started / completed then.
    shown, before = earlier[frames], np.arange(-1, n_steps - 1)
    previous = np.stack([shown >= before, shown > before], axis=-1).astype(np.float32)
    return np.concatenate(
        [
            (observed[:, None] == task.step_actions[None, :]).astype(np.float32)[..., None],
            np.broadcast_to(duration_features(fitted), (n, n_steps, 2)),
            previous,
        ],
        axis=-1,
    )


def chain_step(started: np.ndarray, completed: np.ndarray) -> int:
    """The last instance started but not completed; else the one after the last completed; else 0."""
    active = np.flatnonzero(started & ~completed)
    if active.size:
        return int(active[-1])
    done = np.flatnonzero(completed)
    return min(int(done[-1]) + 1, len(started) - 1) if done.size else 0
