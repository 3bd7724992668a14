"""Training windows: where they start, what a batch gathers, how short windows are masked."""

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.nn.windows import Series, Windows, window_frames, window_starts  # noqa: E402


def test_window_frames_rounds_and_never_drops_to_zero():
    assert window_frames(5.0, 25) == 125
    assert window_frames(5.0, 29.97) == 150
    assert window_frames(0.01, 25) == 1


def test_windows_start_every_stride_and_one_ends_at_the_last_frame():
    np.testing.assert_array_equal(window_starts(12, 5, 3), [0, 3, 6, 7])
    np.testing.assert_array_equal(window_starts(11, 5, 3), [0, 3, 6])
    np.testing.assert_array_equal(window_starts(4, 5, 3), [0])


def test_a_batch_gathers_the_frames_of_each_window_and_masks_short_ones():
    long = Series(np.arange(8.0)[:, None], np.arange(8), window=4, stride=2)
    short = Series(np.arange(100.0, 103.0)[:, None], np.arange(100, 103), window=4, stride=2)
    windows = Windows.cut([long, short])
    assert len(windows) == 4  # starts 0, 2, 4 of the first series, 0 of the second
    x, y, mask = windows.batch(torch.tensor([1, 3]))
    assert x.shape == (2, 4, 1) and x.dtype == torch.float32
    np.testing.assert_array_equal(x[0, :, 0], [2, 3, 4, 5])
    np.testing.assert_array_equal(y[0], [2, 3, 4, 5])
    np.testing.assert_array_equal(x[1, :3, 0], [100, 101, 102])
    np.testing.assert_array_equal(mask, [[True] * 4, [True, True, True, False]])
    assert y.dtype == torch.int64


def test_series_with_different_window_lengths_share_the_longest():
    a = Series(np.ones((10, 2)), np.ones((10, 2), np.float32), window=6, stride=6)
    b = Series(np.ones((10, 2)), np.ones((10, 2), np.float32), window=3, stride=3)
    windows = Windows.cut([a, b])
    _, y, mask = windows.batch(torch.arange(len(windows)))
    assert y.shape[1] == 6 and y.dtype == torch.float32
    np.testing.assert_array_equal(mask.sum(1), [6, 6, 3, 3, 3, 3])
