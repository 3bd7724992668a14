"""The paper's recurrent network (LSTM layers, a fully connected ReLU layer, a linear output), and a
fast one-frame-at-a-time runner of it for online inference."""

from __future__ import annotations

import torch
from torch import nn

LSTMState = list[tuple[torch.Tensor, torch.Tensor]]


class RecurrentNet(nn.Module):
    """``layers`` LSTM layers of ``hidden`` units, a ReLU layer of ``fc`` units, then ``n_outputs`` logits."""

    def __init__(self, n_inputs: int, n_outputs: int, hidden: int = 50, layers: int = 2, fc: int = 50) -> None:
        super().__init__()
        self.lstm = nn.LSTM(n_inputs, hidden, layers, batch_first=True)
        self.fc = nn.Linear(hidden, fc)
        self.out = nn.Linear(fc, n_outputs)

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """Logits at every frame of a batch of sequences ``(batch, frames, n_inputs)``.

        ``state`` is the initial ``(h, c)``, each ``(layers, batch, hidden)``; None is a zero state.
        """
        h, _ = self.lstm(x, state)
        return self.head(h)

    def head(self, h: torch.Tensor) -> torch.Tensor:
        """Logits from the last LSTM layer's output."""
        return self.out(torch.relu(self.fc(h)))


class FrameRunner:
    """Runs a :class:`RecurrentNet` one frame at a time on ``batch`` parallel streams.

    The stream step calls ``torch.lstm_cell`` (the kernel behind ``nn.LSTMCell``) layer by layer
    with the network's own weights: about four times less overhead per frame than ``nn.LSTM`` on
    one frame. It computes the same function as the network, up to float rounding. Call it under
    ``torch.inference_mode()``.
    """

    def __init__(self, net: RecurrentNet) -> None:
        lstm = net.lstm
        self.net = net
        self.hidden = lstm.hidden_size
        self.layers = [
            tuple(getattr(lstm, f"{name}_l{k}").detach() for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"))
            for k in range(lstm.num_layers)
        ]
        self.fc_weight_t = net.fc.weight.detach().t().contiguous()
        self.fc_bias = net.fc.bias.detach()
        self.out_weight_t = net.out.weight.detach().t().contiguous()
        self.out_bias = net.out.bias.detach()

    def zero_state(self, batch: int) -> LSTMState:
        """The hidden and cell state of every layer before the first frame."""
        return [(torch.zeros(batch, self.hidden), torch.zeros(batch, self.hidden)) for _ in self.layers]

    def step(self, x: torch.Tensor, state: LSTMState) -> tuple[torch.Tensor, LSTMState]:
        """Logits ``(batch, n_outputs)`` for one frame's inputs ``(batch, n_inputs)``, and the next state."""
        new_state = []
        h = x
        for (w_ih, w_hh, b_ih, b_hh), hc in zip(self.layers, state):
            h, c = torch.lstm_cell(h, hc, w_ih, w_hh, b_ih, b_hh)
            new_state.append((h, c))
        return self._head(h), new_state

    def window(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(batch, n_outputs)`` at the last frame of ``(batch, frames, n_inputs)``, from a zero state."""
        h, _ = self.net.lstm(x)
        return self._head(h[:, -1])

    def _head(self, h: torch.Tensor) -> torch.Tensor:
        hidden = torch.addmm(self.fc_bias, h, self.fc_weight_t).relu_()
        return torch.addmm(self.out_bias, hidden, self.out_weight_t)


def state_to_lists(state: LSTMState) -> list:
    """An LSTM state as nested lists ``[layer][h or c][stream][unit]``."""
    return [[h.tolist(), c.tolist()] for h, c in state]


def state_from_lists(values: list) -> LSTMState:
    """The inverse of :func:`state_to_lists`."""
    return [(torch.tensor(h, dtype=torch.float32), torch.tensor(c, dtype=torch.float32)) for h, c in values]
