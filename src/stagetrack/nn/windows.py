"""Training windows: fixed-length slices of many recorded sequences, gathered batch by batch.

The paper trains on 5 s windows taken every 1 s. The sequences are stored end to end in one array
and a batch is gathered by index arithmetic, so the windows, which overlap by 80%, are never copied
out one by one. Windows shorter than the longest (a sequence shorter than its window, or a task with
a lower frame rate) come with a mask; the frames past their end are gathered but masked out, which
is harmless because the network is causal.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch


class Series(NamedTuple):
    """One sequence to cut: per-frame inputs and targets, and its window length and stride in frames."""

    inputs: np.ndarray
    targets: np.ndarray
    window: int
    stride: int


def window_frames(seconds: float, fps: float) -> int:
    """A duration in whole frames, at least one."""
    return max(1, round(seconds * fps))


def window_starts(n_frames: int, window: int, stride: int) -> np.ndarray:
    """First frame of every window: every ``stride`` frames, plus one that ends at the last frame."""
    if n_frames <= window:
        return np.zeros(1, dtype=np.int64)
    starts = np.arange(0, n_frames - window + 1, stride)
    if starts[-1] != n_frames - window:
        # Without it the last frames of a trial, its final step, would be trained on less.
        starts = np.append(starts, n_frames - window)
    return starts


@dataclass(frozen=True)
class Windows:
    """All windows of a set of sequences."""

    inputs: torch.Tensor
    targets: torch.Tensor
    starts: torch.Tensor
    lengths: torch.Tensor
    offsets: torch.Tensor

    @classmethod
    def cut(cls, series: Iterable[Series]) -> Windows:
        """The windows of every series, which must share their input width and target shape."""
        series = list(series)
        longest = max(min(s.window, len(s.inputs)) for s in series)
        starts, lengths, first = [], [], 0
        for s in series:
            n = len(s.inputs)
            local = window_starts(n, s.window, s.stride)
            starts.append(first + local)
            lengths.append(np.minimum(s.window, n - local))
            first += n
        # Padding at the end keeps every gathered frame index inside the arrays.
        inputs = np.concatenate([s.inputs for s in series] + [np.zeros((longest, *series[0].inputs.shape[1:]))])
        targets = np.concatenate([s.targets for s in series] + [np.zeros((longest, *series[0].targets.shape[1:]))])
        return cls(
            inputs=torch.as_tensor(inputs, dtype=torch.float32),
            targets=torch.as_tensor(targets.astype(series[0].targets.dtype)),
            starts=torch.as_tensor(np.concatenate(starts)),
            lengths=torch.as_tensor(np.concatenate(lengths)),
            offsets=torch.arange(longest),
        )

    def __len__(self) -> int:
        return len(self.starts)

    def batch(self, index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Inputs ``(b, frames, n_inputs)``, targets ``(b, frames, ...)`` and mask ``(b, frames)`` of some windows."""
        frames = self.starts[index, None] + self.offsets
        mask = self.offsets < self.lengths[index, None]
        return self.inputs[frames], self.targets[frames], mask
