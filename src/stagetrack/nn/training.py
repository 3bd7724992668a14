"""The training loop shared by the neural trackers: Adam on shuffled windows, losses over unmasked frames."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from itertools import count

import torch
import torch.nn.functional as F

from stagetrack.nn.networks import RecurrentNet
from stagetrack.nn.windows import Windows

Loss = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]
#: Called after every optimiser step as ``hook(step, total_steps, epochs)``; see :func:`reporting_steps`.
StepHook = Callable[[int, int, int], None]

_step_hook: ContextVar[StepHook | None] = ContextVar("stagetrack_step_hook", default=None)


def masked_cross_entropy(logits: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean cross-entropy over the frames in ``mask``; ``targets`` are class indices."""
    return F.cross_entropy(logits[mask], targets[mask])


def masked_binary_cross_entropy(logits: torch.Tensor, targets: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean binary cross-entropy of ``sigmoid(logits)`` over the frames in ``mask`` (computed stably)."""
    return F.binary_cross_entropy_with_logits(logits[mask], targets[mask])


def train_network(
    windows: Windows,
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
) -> tuple[RecurrentNet, list[float]]:
    """A new network trained with Adam on the windows, and its mean training loss per epoch.

    The initial weights and the order of the batches come from ``seed`` alone; torch's global
    random state is left as it was. Training runs on one thread (see :func:`one_thread`).
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = RecurrentNet(n_inputs, n_outputs, hidden=hidden, layers=layers, fc=fc)
    generator = torch.Generator().manual_seed(seed)
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    report_steps(optimiser, epochs, -(-len(windows) // batch_size))
    history = []
    net.train()
    with one_thread():
        for _ in range(epochs):
            history.append(_epoch(net, windows, loss, optimiser, batch_size, generator))
    net.eval()
    return net, history


@contextmanager
def reporting_steps(hook: StepHook) -> Iterator[None]:
    """Call ``hook(step, total_steps, epochs)`` after every optimiser step of the trainings run inside."""
    token = _step_hook.set(hook)
    try:
        yield
    finally:
        _step_hook.reset(token)


def report_steps(optimiser: torch.optim.Optimizer, epochs: int, steps_per_epoch: int) -> None:
    """Attach the hook of :func:`reporting_steps`, if one is set, to the optimiser's steps.

    Every training loop calls this once, after making its optimiser, so that benchmarks can show
    its progress (epoch and optimiser step) without the loop knowing about progress displays.
    """
    hook = _step_hook.get()
    if hook is not None:
        steps = count(1)
        optimiser.register_step_post_hook(lambda *_: hook(next(steps), epochs * steps_per_epoch, epochs))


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


def _epoch(
    net: RecurrentNet,
    windows: Windows,
    loss: Loss,
    optimiser: torch.optim.Optimizer,
    batch_size: int,
    generator: torch.Generator,
) -> float:
    """One pass over the windows in a random order; the mean loss per frame."""
    total, frames = 0.0, 0
    for index in torch.randperm(len(windows), generator=generator).split(batch_size):
        x, y, mask = windows.batch(index)
        value = loss(net(x), y, mask)
        optimiser.zero_grad()
        value.backward()
        optimiser.step()
        n = int(mask.sum())
        total += value.item() * n
        frames += n
    return total / frames
