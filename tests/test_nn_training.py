"""The shared training loop: it learns, it is seeded, and it leaves torch's global settings alone."""

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.nn.training import masked_cross_entropy, one_thread, train_network  # noqa: E402
from stagetrack.nn.windows import Series, Windows  # noqa: E402


def copy_task_windows() -> Windows:
    """Target = the input class of the same frame: learnable in a few epochs."""
    rng = np.random.default_rng(0)
    classes = rng.integers(0, 3, 400)
    return Windows.cut([Series(np.eye(3)[classes], classes, window=20, stride=5)])


def fit(seed: int = 0):
    return train_network(
        copy_task_windows(), masked_cross_entropy, n_inputs=3, n_outputs=3,
        hidden=8, layers=2, fc=8, epochs=8, batch_size=16, lr=1e-2, seed=seed,
    )


def test_loss_falls_and_there_is_one_value_per_epoch():
    _, history = fit()
    assert len(history) == 8
    assert history[-1] < 0.5 * history[0]


def test_same_seed_same_weights_other_seed_other_weights():
    a, _ = fit(0)
    b, _ = fit(0)
    c, _ = fit(1)
    for (name, wa), wb, wc in zip(a.state_dict().items(), b.state_dict().values(), c.state_dict().values()):
        assert torch.equal(wa, wb), name
    assert not torch.equal(a.fc.weight, c.fc.weight)


def test_global_random_state_and_thread_count_are_left_alone():
    threads = torch.get_num_threads()
    before = torch.get_rng_state()
    fit()
    assert torch.equal(torch.get_rng_state(), before)
    assert torch.get_num_threads() == threads


def test_one_thread_restores_the_count_after_an_error():
    threads = torch.get_num_threads()
    with pytest.raises(RuntimeError), one_thread():
        assert torch.get_num_threads() == 1
        raise RuntimeError
    assert torch.get_num_threads() == threads
