"""Whole-trial sequences: block means and their causal hold, padded batches, carried chunks."""

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.nn.networks import RecurrentNet  # noqa: E402
from stagetrack.nn.sequences import (  # noqa: E402
    block_frames,
    block_means,
    block_targets,
    carried_batches,
    carried_chunks,
    frame_estimates,
    groups,
    padded_batch,
)
from stagetrack.nn.windows import Series  # noqa: E402


def test_blocks_of_frames_at_a_rate():
    assert block_frames(25, 5.0) == 5 and block_frames(30, 5.0) == 6 and block_frames(5, 10.0) == 1


def test_block_means_and_the_step_each_block_estimates():
    frames = np.eye(3)[[0, 0, 1, 1, 1, 2, 2]]
    np.testing.assert_allclose(block_means(frames, 3), [[2 / 3, 1 / 3, 0], [0, 2 / 3, 1 / 3]], rtol=1e-6)
    np.testing.assert_array_equal(block_targets(np.array([0, 0, 1, 1, 1, 2, 2]), 3), [1, 2])  # frames 2 and 5


def test_each_block_estimate_is_held_from_its_last_frame_to_the_next_blocks_last():
    # Blocks of 3: block 0 ends at frame 2, block 1 at frame 5; frames 0-1 keep the initial step.
    np.testing.assert_array_equal(frame_estimates(np.array([4, 7]), 8, 3, initial=0), [0, 0, 4, 4, 4, 7, 7, 7])
    np.testing.assert_array_equal(frame_estimates(np.array([], np.int64), 2, 3), [0, 0])


def test_padded_batches_mask_the_padding():
    x, y, mask = padded_batch([np.ones((3, 2)), np.ones((1, 2))], [np.array([1, 2, 3]), np.array([4])])
    assert x.shape == (2, 3, 2) and x.dtype == torch.float32 and y.dtype == torch.int64
    np.testing.assert_array_equal(mask, [[True, True, True], [True, False, False]])
    np.testing.assert_array_equal(y, [[1, 2, 3], [4, 0, 0]])


def test_groups_cover_everything_once_in_groups_of_at_most_size():
    parts = groups(10, 4, np.random.default_rng(0))
    assert [len(p) for p in parts] == [4, 3, 3] and sorted(np.concatenate(parts)) == list(range(10))


def test_carried_chunks_compute_what_one_pass_over_the_whole_sequence_does():
    torch.manual_seed(0)
    net = RecurrentNet(3, 2, hidden=5, layers=2, fc=4).eval()
    batch = padded_batch([np.random.default_rng(1).random((23, 3))] * 2, [np.zeros(23, np.int64)] * 2)
    chunks = list(carried_chunks(net, batch, 5))
    assert len(chunks) == 5 and chunks[0][0][1] is None and chunks[-1][0][0].shape[1] == 3
    with torch.no_grad():
        pieces = torch.cat([net(x, state) for (x, state), _, _ in chunks], dim=1)
        np.testing.assert_allclose(pieces, net(batch[0]), atol=1e-5)


def test_carried_batches_group_series_of_one_window_length():
    net = RecurrentNet(1, 2, hidden=3, layers=1, fc=3)
    series = [Series(np.ones((n, 1)), np.zeros(n, np.int64), window, 1) for n, window in [(10, 4), (6, 4), (9, 3)]]
    batches = list(carried_batches(net, series, 8, np.random.default_rng(0)))
    widths = sorted((x.shape[0], x.shape[1]) for (x, _), _, _ in batches)
    # The window-4 pair in chunks of 4, 4, 2 frames; the window-3 series alone in 3 chunks of 3.
    assert widths == [(1, 3), (1, 3), (1, 3), (2, 2), (2, 4), (2, 4)]
