"""The recurrent network and its one-frame runner compute the same function."""

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.nn.networks import FrameRunner, RecurrentNet, state_from_lists, state_to_lists  # noqa: E402


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return RecurrentNet(4, 3, hidden=6, layers=2, fc=5).eval()


def test_shapes(net):
    assert net(torch.zeros(2, 7, 4)).shape == (2, 7, 3)
    runner = FrameRunner(net)
    state = runner.zero_state(5)
    assert [tuple(h.shape) for h, _ in state] == [(5, 6), (5, 6)]
    logits, state = runner.step(torch.zeros(5, 4), state)
    assert logits.shape == (5, 3) and state[1][1].shape == (5, 6)


def test_stepping_frame_by_frame_equals_the_whole_sequence(net):
    x = torch.randn(3, 20, 4)
    runner = FrameRunner(net)
    with torch.inference_mode():
        whole = net(x)
        state = runner.zero_state(3)
        stepped = []
        for t in range(20):
            logits, state = runner.step(x[:, t], state)
            stepped.append(logits)
        last = runner.window(x)
    np.testing.assert_allclose(torch.stack(stepped, 1), whole, atol=1e-5)
    np.testing.assert_allclose(last, whole[:, -1], atol=1e-6)


def test_state_survives_nested_lists(net):
    runner = FrameRunner(net)
    with torch.inference_mode():
        _, state = runner.step(torch.randn(2, 4), runner.zero_state(2))
    restored = state_from_lists(state_to_lists(state))
    for (h, c), (h2, c2) in zip(state, restored):
        assert torch.equal(h, h2) and torch.equal(c, c2)
