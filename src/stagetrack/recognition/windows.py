"""Windows of skeleton features ending at (or centred on) a frame, gathered by index arithmetic.

The recognizer sees ``n`` frames sampled at its own frame rate: for a trial at ``fps`` and a
network at ``net_fps`` the window of frame ``t`` holds frames ``t - k * step`` (``step = fps /
net_fps``, rounded to the nearest frame), ``k = n - 1 .. 0``, so its last frame is ``t`` itself
(causal, the default) or ``t`` lies in its middle (offline). Frames outside the trial are padding:
all zero, visibility 0. Temporal jitter stretches a window by a random speed factor while keeping
its anchor frame, so the label stays that of frame ``t``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch


def frame_offsets(n_frames: int, step: float, causal: bool) -> np.ndarray:
    """Offsets of a window's frames from its anchor frame, in trial frames (floats, before rounding)."""
    k = np.arange(n_frames) - (n_frames - 1 if causal else (n_frames - 1) // 2)
    return k * step


@dataclass(frozen=True)
class WindowSource:
    """The features of several trials, end to end, with one row of padding after them."""

    features: torch.Tensor  # (total frames + 1, joints, channels)
    starts: np.ndarray  # first row of each trial
    lengths: np.ndarray  # frames of each trial

    @classmethod
    def stack(cls, features: Sequence[np.ndarray]) -> WindowSource:
        """Trials' features ``(frames, joints, channels)`` stored end to end."""
        lengths = np.array([len(f) for f in features])
        padding = np.zeros((1, *features[0].shape[1:]), dtype=np.float32)
        return cls(
            features=torch.from_numpy(np.concatenate([*features, padding]).astype(np.float32)),
            starts=np.concatenate([[0], np.cumsum(lengths)[:-1]]),
            lengths=lengths,
        )

    def gather(
        self, trial: np.ndarray, anchor: np.ndarray, offsets: np.ndarray, speed: np.ndarray | None = None
    ) -> torch.Tensor:
        """Windows ``(b, channels, frames, joints)`` of trials ``trial`` anchored at frames ``anchor``."""
        stretch = offsets[None] if speed is None else offsets[None] * speed[:, None]
        frames = anchor[:, None] + np.rint(stretch).astype(np.int64)
        inside = (frames >= 0) & (frames < self.lengths[trial][:, None])
        rows = np.where(inside, self.starts[trial][:, None] + frames, len(self.features) - 1)
        return self.features[torch.from_numpy(rows)].permute(0, 3, 1, 2).contiguous()


def augment(
    windows: torch.Tensor, dims: int, rng: np.random.Generator, rotation_deg: float, scale: float, shift: float
) -> torch.Tensor:
    """Windows with a random rotation, scale and shift each (one per window, as ST-GCN's ``random_move``).

    3D skeletons turn about the camera's vertical (y) axis, 2D ones in the image plane. Masked
    joints stay at zero. ``windows`` is ``(b, dims + 1, frames, joints)``; the last channel is
    the visibility flag.
    """
    b = windows.shape[0]
    angle = np.deg2rad(rng.uniform(-rotation_deg, rotation_deg, b))
    cos, sin = np.cos(angle), np.sin(angle)
    matrix = np.zeros((b, dims, dims))
    if dims == 3:
        # Rotation about y mixes x and z.
        matrix[:, 0, 0], matrix[:, 0, 2], matrix[:, 1, 1], matrix[:, 2, 0], matrix[:, 2, 2] = cos, sin, 1, -sin, cos
    else:
        matrix[:, 0, 0], matrix[:, 0, 1], matrix[:, 1, 0], matrix[:, 1, 1] = cos, -sin, sin, cos
    matrix *= rng.uniform(1 - scale, 1 + scale, b)[:, None, None]
    offset = rng.uniform(-shift, shift, (b, dims))
    coordinates, visible = windows[:, :dims], windows[:, dims:]
    moved = torch.einsum("bij,bjtv->bitv", torch.as_tensor(matrix, dtype=windows.dtype), coordinates)
    moved = (moved + torch.as_tensor(offset, dtype=windows.dtype)[:, :, None, None]) * visible
    return torch.cat([moved, visible], dim=1)
