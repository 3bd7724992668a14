"""The training loop shared by the neural trackers: Adam on shuffled windows, losses over unmasked frames."""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F

from stagetrack.nn.networks import RecurrentNet
from stagetrack.nn.windows import Windows

Loss = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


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
    random state is left as it was.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = RecurrentNet(n_inputs, n_outputs, hidden=hidden, layers=layers, fc=fc)
    generator = torch.Generator().manual_seed(seed)
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    history = []
    net.train()
    for _ in range(epochs):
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
        history.append(total / frames)
    net.eval()
    return net, history
