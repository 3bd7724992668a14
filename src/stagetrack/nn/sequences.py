"""Whole trials as training sequences: padded batches, consecutive chunks with a carried state, block means.

Padding: trials of different lengths are padded at the end to the longest and the padding masked.

Carried chunks (truncated backpropagation through time): each trial is cut into consecutive chunks
that are trained in time order, every chunk starting from the state in which the network, as it is
after the previous chunk's step, leaves that chunk. Training then sees what the network sees at
inference, when it runs over the whole trial, while gradients reach back one chunk only.

Block means: a network at a reduced input rate (:class:`~stagetrack.trackers.trial_lstm.TrialLSTM`)
takes one input per block of ``block`` frames, the mean of the block's per-frame vectors (one-hot
actions or probability vectors), available once the block's last frame has been seen. Its output
at block ``k`` is the estimate of the frames from the last frame of block ``k`` until the last frame
of block ``k + 1`` (exclusive), so it is causal; the frames before the first block's last one keep
the initial estimate.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
import torch

from stagetrack.nn.networks import RecurrentNet
from stagetrack.nn.training import Batch
from stagetrack.nn.windows import Series


def block_frames(fps: float, rate_hz: float) -> int:
    """Frames per input block at ``rate_hz`` inputs per second, at least one."""
    return max(1, round(fps / rate_hz))


def block_means(frames: np.ndarray, block: int) -> np.ndarray:
    """``(frames // block, n)``: the mean of every complete block of the per-frame vectors ``(frames, n)``."""
    n_blocks = len(frames) // block
    return frames[: n_blocks * block].reshape(n_blocks, block, -1).mean(axis=1, dtype=np.float32)


def block_targets(steps: np.ndarray, block: int) -> np.ndarray:
    """The step at the last frame of every complete block: what the block's output estimates."""
    return np.asarray(steps)[block - 1 : (len(steps) // block) * block : block]


def frame_estimates(block_steps: np.ndarray, n_frames: int, block: int, initial: int = 0) -> np.ndarray:
    """Per-frame estimates from per-block ones: each held from its block's last frame on."""
    index = (np.arange(n_frames) + 1) // block - 1
    held = np.asarray(block_steps)[np.clip(index, 0, None)] if len(block_steps) else np.zeros(n_frames, np.int64)
    return np.where(index >= 0, held, initial)


def padded(arrays: Sequence[np.ndarray], dtype=np.float32) -> np.ndarray:
    """Arrays of different lengths stacked along a new first axis, zero-padded at the end to the longest."""
    out = np.zeros((len(arrays), max(len(a) for a in arrays), *arrays[0].shape[1:]), dtype=dtype)
    for i, a in enumerate(arrays):
        out[i, : len(a)] = a
    return out


def padded_batch(inputs: Sequence[np.ndarray], targets: Sequence[np.ndarray]) -> Batch:
    """Inputs ``(b, steps, n_inputs)``, targets ``(b, steps, ...)`` and mask ``(b, steps)`` of sequences padded to the longest."""
    mask = padded([np.ones(len(x), bool) for x in inputs], bool)
    return (
        torch.from_numpy(padded(inputs)),
        torch.from_numpy(padded(targets, np.asarray(targets[0]).dtype)),
        torch.from_numpy(mask),
    )


def groups(n: int, size: int, rng: np.random.Generator) -> list[np.ndarray]:
    """``0..n-1`` in a random order, cut into as few groups of at most ``size`` as possible, of equal sizes."""
    return np.array_split(rng.permutation(n), -(-n // max(1, size)))


def carried_chunks(net: RecurrentNet, batch: Batch, chunk: int) -> Iterator[Batch]:
    """The batch's consecutive chunks of ``chunk`` steps, in time order, inputs as ``(x, (h, c))``.

    Each chunk's initial state is the one in which ``net`` (with its weights as they are when the
    next chunk is asked for, i.e. after the previous chunk's optimiser step) leaves the previous chunk.
    """
    x, y, mask = batch
    state = None
    for start in range(0, x.shape[1], chunk):
        piece = x[:, start : start + chunk]
        yield (piece, state), y[:, start : start + chunk], mask[:, start : start + chunk]
        with torch.inference_mode():
            _, (h, c) = net.lstm(piece, state)
        state = (h.clone(), c.clone())


def carried_batches(net: RecurrentNet, series: Sequence[Series], batch_size: int, rng: np.random.Generator) -> Iterator[Batch]:
    """One epoch over the series in carried chunks of their ``window`` frames (their ``stride`` is not used).

    Series of one window length are shuffled into groups of at most ``batch_size``, the groups taken
    in a random order, and each group's chunks in time order (:func:`carried_chunks`).
    """
    by_length: dict[int, list[Series]] = {}
    for s in series:
        by_length.setdefault(s.window, []).append(s)
    work = [
        ([members[i] for i in group], window)
        for window, members in by_length.items()
        for group in groups(len(members), batch_size, rng)
    ]
    for k in rng.permutation(len(work)):
        members, window = work[k]
        yield from carried_chunks(net, padded_batch([s.inputs for s in members], [s.targets for s in members]), window)
