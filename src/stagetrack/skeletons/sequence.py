"""Skeleton sequences and their normalisation into network inputs.

A :class:`Skeleton` holds per-frame joint positions and a confidence per joint (0 = not found).
Readers that give no confidence (HA4M's ``UpSkel``/``ArmSkel`` arrays) mark a joint at exactly
(0, 0, 0) as missing. A joint is **visible** when its confidence reaches the layout's (or the
caller's) threshold; the others are masked: their coordinates are set to 0 *and* a visibility
channel says so, so the network never mistakes a missing joint for one at the centre.

Normalisation is causal, so that an estimate at frame t never depends on later frames: the centre
is the mean of the layout's centre joints in the frame (the last frame where they were visible,
if not), the scale is the running mean, over the frames so far, of the distance between the two
scale joints (the shoulders). Frames with no centre or scale yet are masked whole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stagetrack.errors import DataError
from stagetrack.skeletons.layouts import Layout


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Joint positions ``(frames, joints, dims)`` and confidences ``(frames, joints)`` of one recording."""

    positions: np.ndarray
    confidence: np.ndarray
    source: str = ""

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.positions)


def make_skeleton(
    positions: np.ndarray, confidence: np.ndarray | None, layout: Layout, source: str, first_frame: int = 0
) -> Skeleton:
    """A checked skeleton of ``layout``: the right joint count and dimensions, finite coordinates.

    Without ``confidence``, a joint at exactly the origin is missing (confidence 0) and every
    other joint has confidence 1. Errors name ``source``, the frame (counted from ``first_frame``)
    and the joint.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 3 or positions.shape[1:] != (layout.n_joints, layout.dims):
        raise DataError(
            f"{source}: skeleton of shape {positions.shape}, expected (frames, {layout.n_joints}, {layout.dims}) "
            f"for layout {layout.name!r} ({layout.n_joints} joints)"
        )
    if len(positions) == 0:
        raise DataError(f"{source}: skeleton has no frames")
    bad = ~np.isfinite(positions).all(axis=2)
    if bad.any():
        frame, joint = np.argwhere(bad)[0]
        raise DataError(
            f"{source}: frame {first_frame + frame}, joint {joint} ({layout.joints[joint]}): "
            f"coordinates {positions[frame, joint].tolist()}, "
            "expected finite numbers (mark a missing joint by confidence 0, or by (0, 0, 0) in a file without confidences)"
        )
    if confidence is None:
        confidence = (positions != 0).any(axis=2).astype(np.float64)
    confidence = np.asarray(confidence, dtype=np.float64)
    if confidence.shape != positions.shape[:2] or not np.isfinite(confidence).all():
        raise DataError(
            f"{source}: confidences of shape {confidence.shape}, expected finite values of shape {positions.shape[:2]}"
        )
    return Skeleton(positions, confidence, source)


def normalised_features(skeleton: Skeleton, layout: Layout, min_confidence: float | None = None) -> np.ndarray:
    """Network inputs ``(frames, joints, dims + 1)`` float32 of a whole recording (see :class:`Normaliser`)."""
    return Normaliser(layout, min_confidence).transform(skeleton.positions, skeleton.confidence)


class Normaliser:
    """Causal normalisation of a stream of frames: centred, scaled coordinates and a visibility flag.

    It keeps what the frames so far determine (the running sum and count of the scale length, the
    last visible centre), so a stream fed frame by frame gives exactly the features of the whole
    recording fed at once.
    """

    def __init__(self, layout: Layout, min_confidence: float | None = None) -> None:
        self.layout = layout
        self.min_confidence = layout.min_confidence if min_confidence is None else min_confidence
        self._length_sum = 0.0
        self._length_count = 0
        self._centre = np.full(layout.dims, np.nan)

    def transform(self, positions: np.ndarray, confidence: np.ndarray) -> np.ndarray:
        """Features ``(frames, joints, dims + 1)`` of the next frames ``(frames, joints, dims)``."""
        layout = self.layout
        visible = confidence >= self.min_confidence
        centre_joints = list(layout.centre)
        centre = self._carried_centre(positions[:, centre_joints].mean(axis=1), visible[:, centre_joints].all(axis=1))
        left, right = layout.scale
        scale_seen = visible[:, left] & visible[:, right]
        lengths = np.linalg.norm(positions[:, left] - positions[:, right], axis=1) * scale_seen
        counts = self._length_count + np.cumsum(scale_seen)
        sums = self._length_sum + np.cumsum(lengths)
        self._length_count, self._length_sum = int(counts[-1]), float(sums[-1])
        with np.errstate(invalid="ignore", divide="ignore"):
            scale = sums / counts
        usable = np.isfinite(centre).all(axis=1) & (counts > 0) & (scale > 0)
        visible = visible & usable[:, None]
        shifted = positions - np.where(usable[:, None], centre, 0.0)[:, None]
        coordinates = shifted / np.where(usable, scale, 1.0)[:, None, None]
        features = np.concatenate([np.where(visible[..., None], coordinates, 0.0), visible[..., None]], axis=2)
        return features.astype(np.float32)

    def _carried_centre(self, centres: np.ndarray, seen: np.ndarray) -> np.ndarray:
        """Each frame's centre, or the last one seen before it (NaN if none was seen yet)."""
        values = np.concatenate([self._centre[None], centres])
        valid = np.concatenate([[np.isfinite(self._centre).all()], seen])
        last = np.maximum.accumulate(np.where(valid, np.arange(len(valid)), 0))
        carried = values[last]
        self._centre = carried[-1].copy()
        return carried[1:]
