"""The training loop shared by the neural trackers: Adam on batches drawn afresh every epoch.

Each epoch's batches come from a function of the epoch number, so that a tracker can redraw its
simulated noise every epoch. A budget is stated both ways: at least ``epochs`` epochs and at least
``min_steps`` optimiser steps, whichever ends later, so that a small data set (few batches per
epoch) is not silently under-trained. With a ``validate`` function the loop also scores the
network every ``eval_every`` epochs and keeps the weights of the best score (early stopping: the
epoch to stop at is chosen on the validation score).
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field

import torch
import torch.nn.functional as F

from stagetrack.nn.networks import RecurrentNet
from stagetrack.nn.windows import Windows

Loss = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
#: ``(inputs, targets, mask)`` of one optimiser step.
Batch = tuple[torch.Tensor, torch.Tensor, torch.Tensor]
#: The batches of an epoch, given the epoch number (from 0).
EpochBatches = Callable[[int], Iterable[Batch]]
#: Windows drawn afresh every epoch, given the epoch number and the network as it is then.
EpochWindows = Callable[[int, RecurrentNet], Windows]
#: Called after every optimiser step as ``hook(step, total_steps, epochs)``; see :func:`reporting_steps`.
StepHook = Callable[[int, int, int], None]

_step_hook: ContextVar[StepHook | None] = ContextVar("stagetrack_step_hook", default=None)


@dataclass
class Training:
    """A trained network and how it was trained.

    ``history`` is the mean training loss per epoch; ``steps`` counts optimiser steps; ``seconds``
    is the wall time of the training. With early stopping, ``best_epoch`` is the epoch (from 1)
    whose weights were kept and ``scores`` the validation score of each evaluation, as ``(epoch, score)``.
    """

    net: RecurrentNet
    history: list[float]
    steps: int
    best_epoch: int | None = None
    scores: list[tuple[int, float]] = field(default_factory=list)
    seconds: float = 0.0
    #: With restarts (:func:`best_restart`), the best validation score of every network trained.
    restart_scores: list[float] = field(default_factory=list)

    @property
    def epochs(self) -> int:
        """Epochs run."""
        return len(self.history)

    @property
    def best_score(self) -> float:
        """The best validation score of the training (minus infinity without one)."""
        return max((score for _, score in self.scores), default=-math.inf)


def best_restart(trainings: list[Training]) -> Training:
    """Of networks trained alike but from different seeds, the one with the best validation score.

    The first wins a tie. The result also records every restart's best score, and its ``seconds``
    are those of all the trainings.
    """
    best = max(trainings, key=lambda training: training.best_score)
    best.restart_scores = [training.best_score for training in trainings]
    best.seconds = sum(training.seconds for training in trainings)
    return best


def masked_cross_entropy(logits: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy over the frames in ``mask``; ``targets`` are class indices."""
    return F.cross_entropy(logits[mask], targets[mask])


def masked_binary_cross_entropy(logits: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean binary cross-entropy of ``sigmoid(logits)`` over the frames in ``mask`` (computed stably)."""
    return F.binary_cross_entropy_with_logits(logits[mask], targets[mask])


def new_network(n_inputs: int, n_outputs: int, *, hidden: int, layers: int, fc: int, seed: int) -> RecurrentNet:
    """A network with initial weights from ``seed`` alone; torch's global random state is left as it was."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return RecurrentNet(n_inputs, n_outputs, hidden=hidden, layers=layers, fc=fc)


def window_batches(windows: Windows | EpochWindows, net: RecurrentNet, batch_size: int, seed: int) -> EpochBatches:
    """Every epoch, the windows (or ``windows(epoch, net)``, drawn afresh) in a random order, ``batch_size`` at a time."""
    generator = torch.Generator().manual_seed(seed)

    def batches(epoch: int) -> Iterator[Batch]:
        drawn = windows(epoch, net) if callable(windows) else windows
        for index in torch.randperm(len(drawn), generator=generator).split(batch_size):
            yield drawn.batch(index)

    return batches


def train_network(
    windows: Windows | EpochWindows,
    loss: Loss,
    *,
    n_inputs: int,
    n_outputs: int,
    hidden: int,
    layers: int,
    fc: int,
    epochs: int,
    batch_size: int,
    lr: float,
    seed: int,
    min_steps: int = 0,
) -> Training:
    """A new network trained with Adam on shuffled windows, for ``epochs`` epochs and at least ``min_steps`` steps.

    ``windows`` may be a function of the epoch and of the network being trained that draws them
    afresh (new noise, states or inputs that the network itself produces). The initial weights and
    the order of the batches come from ``seed`` alone.
    """
    net = new_network(n_inputs, n_outputs, hidden=hidden, layers=layers, fc=fc, seed=seed)
    return fit(net, window_batches(windows, net, batch_size, seed), loss, lr=lr, epochs=epochs, min_steps=min_steps)


def fit(
    net: RecurrentNet,
    batches: EpochBatches,
    loss: Loss,
    *,
    lr: float,
    epochs: int,
    min_steps: int = 0,
    max_epochs: int | None = None,
    validate: Callable[[RecurrentNet], float] | None = None,
    eval_every: int = 1,
    clip: float | None = None,
    anneal: bool = False,
) -> Training:
    """Train ``net`` with Adam until ``epochs`` epochs and ``min_steps`` steps are done.

    ``max_epochs`` caps the epochs that ``min_steps`` may add. With ``validate`` (higher is better),
    the network is scored every ``eval_every`` epochs and the best weights are kept in the end.
    ``clip`` bounds the gradient norm. With
    ``anneal``, the learning rate falls from ``lr`` to 0 along a half cosine over ``max_epochs``
    epochs. Training runs on one thread (see :func:`one_thread`).
    """
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, max_epochs or epochs) if anneal else None
    training = Training(net, [], 0)
    start = time.perf_counter()
    best, best_score = None, -math.inf
    reporter = _StepReporter(epochs, min_steps, max_epochs)
    net.train()
    with one_thread():
        while len(training.history) < epochs or training.steps < min_steps:
            if max_epochs is not None and len(training.history) >= max_epochs:
                break
            total, frames = 0.0, 0
            for x, y, mask in batches(len(training.history)):
                # Inputs with an initial state come as (x, (h, c)).
                value = loss(net(*x) if isinstance(x, tuple) else net(x), y, mask)
                optimiser.zero_grad()
                value.backward()
                if clip is not None:
                    torch.nn.utils.clip_grad_norm_(net.parameters(), clip)
                optimiser.step()
                training.steps += 1
                reporter.step(training.steps)
                n = int(mask.sum())
                total += value.item() * n
                frames += n
            training.history.append(total / frames)
            reporter.epoch_done(training.steps)
            if schedule is not None:
                schedule.step()
            epoch = len(training.history)
            if validate is not None and epoch % eval_every == 0:
                score = _score(net, validate)
                training.scores.append((epoch, score))
                if score > best_score:
                    best, best_score, training.best_epoch = copy.deepcopy(net.state_dict()), score, epoch
    reporter.finish(training.steps, len(training.history))
    if best is not None:
        net.load_state_dict(best)
    net.eval()
    training.seconds = time.perf_counter() - start
    return training


@contextmanager
def reporting_steps(hook: StepHook) -> Iterator[None]:
    """Call ``hook(step, total_steps, epochs)`` after every optimiser step of the trainings run inside.

    Benchmarks show a training's progress (epoch and optimiser step) this way, without the
    training loop knowing about progress displays. The totals are what the budget plans; the
    last call of a training has ``step == total_steps``.
    """
    token = _step_hook.set(hook)
    try:
        yield
    finally:
        _step_hook.reset(token)


class _StepReporter:
    """Passes a training's optimiser steps to the hook of :func:`reporting_steps`, if one is set."""

    def __init__(self, epochs: int, min_steps: int, max_epochs: int | None) -> None:
        self.hook = _step_hook.get()
        self.budget = epochs, min_steps, max_epochs
        #: Optimiser steps of the first epoch, once it is over (batches may be drawn lazily).
        self.per_epoch: int | None = None

    def step(self, steps: int) -> None:
        if self.hook is None:
            return
        # Until the first epoch ends, and when epochs vary in length, the plan is an estimate.
        per_epoch = self.per_epoch or steps + 1
        epochs = self._planned_epochs(per_epoch)
        self.hook(steps, max(epochs * per_epoch, steps + 1), epochs)

    def epoch_done(self, steps: int) -> None:
        if self.per_epoch is None:
            self.per_epoch = steps

    def finish(self, steps: int, epochs_run: int) -> None:
        if self.hook is not None and steps:
            self.hook(steps, steps, epochs_run)

    def _planned_epochs(self, per_epoch: int) -> int:
        epochs, min_steps, max_epochs = self.budget
        planned = max(epochs, -(-min_steps // per_epoch))
        return planned if max_epochs is None else min(planned, max_epochs)


def _score(net: RecurrentNet, validate: Callable[[RecurrentNet], float]) -> float:
    net.eval()
    with torch.inference_mode():
        score = float(validate(net))
    net.train()
    return score


@contextmanager
def one_thread() -> Iterator[None]:
    """Run torch on one thread, then restore its thread count.

    Networks this small gain little from intra-op threads and lose up to twentyfold when the
    cores are shared with other work (measured, one 128 x 125-frame batch: 0.14 s on one thread,
    0.11 s on two idle cores, 2.8 s on two busy ones).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
