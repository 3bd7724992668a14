"""The recognizer run live: one skeleton frame in, the class probabilities of the window ending there out.

It normalises each frame causally (:class:`~stagetrack.skeletons.sequence.Normaliser`), keeps the
frames its window needs in a ring buffer and classifies the window that ends at the newest frame:
the same numbers as :meth:`SkeletonRecognizer.predict_proba` on the whole recording (tested), at
the cost of one network pass per frame, on torch's current number of threads. ``bfloat16=True``
runs the network under ``torch.autocast`` in bfloat16: about 1.3 times faster on CPUs with
bfloat16 instructions (AVX-512 BF16, AMX; measured on this project's machine), probabilities
within 0.02 of float32 (tested).
"""

from __future__ import annotations

import numpy as np
import torch

from stagetrack.errors import DataError
from stagetrack.recognition.recognizer import SkeletonRecognizer
from stagetrack.skeletons.sequence import Normaliser, make_skeleton


class OnlineRecognizer:
    """A causal recognizer fed one frame at a time from a camera at ``fps``."""

    def __init__(self, recognizer: SkeletonRecognizer, fps: float, bfloat16: bool = False) -> None:
        if not recognizer.causal:
            raise DataError("recognizer: trained with causal=False (windows centred on the frame); it cannot run online")
        recognizer._check_fitted()
        self.recognizer = recognizer
        self.fps = fps
        self.bfloat16 = bfloat16
        self._rows = np.rint(recognizer.offsets(fps)).astype(np.int64)
        self._span = int(-self._rows.min()) + 1
        layout = recognizer.skeleton_layout
        self._shape = (self._span, layout.n_joints, layout.n_channels)
        self.reset()

    def reset(self) -> None:
        """Start a new recording."""
        self._normaliser = Normaliser(self.recognizer.skeleton_layout, self.recognizer.min_confidence)
        self._buffer = np.zeros(self._shape, dtype=np.float32)
        self.n_frames_ = 0

    def update(self, positions: np.ndarray, confidence: np.ndarray | None = None) -> np.ndarray:
        """Class probabilities ``(n_classes,)`` after the frame ``positions (joints, dims)``.

        ``confidence (joints,)`` as in the layout's files; without it a joint at the origin is missing.
        """
        layout = self.recognizer.skeleton_layout
        frame = make_skeleton(
            np.asarray(positions)[None], None if confidence is None else np.asarray(confidence)[None], layout,
            "live skeleton", self.n_frames_,
        )
        self._buffer[self.n_frames_ % self._span] = self._normaliser.transform(frame.positions, frame.confidence)[0]
        self.n_frames_ += 1
        frames = self.n_frames_ - 1 + self._rows
        window = np.where((frames >= 0)[:, None, None], self._buffer[frames % self._span], 0.0)
        x = torch.from_numpy(np.ascontiguousarray(window.transpose(2, 0, 1)[None], dtype=np.float32))
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bfloat16):
            logits = self.recognizer.model_(x).float()
        return torch.softmax(logits, dim=1)[0].numpy().astype(np.float64)
