"""The shared training loop: it learns, it is seeded, its budget is kept both ways, early stopping keeps the best."""

import os
import platform
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack import PINNED_KERNELS  # noqa: E402
from stagetrack.nn.training import fit, masked_cross_entropy, new_network, one_thread, train_network  # noqa: E402
from stagetrack.nn.windows import Series, Windows  # noqa: E402


def copy_task_windows() -> Windows:
    """Target = the input class of the same frame: learnable in a few epochs."""
    rng = np.random.default_rng(0)
    classes = rng.integers(0, 3, 400)
    return Windows.cut([Series(np.eye(3)[classes], classes, window=20, stride=5)])


def train(seed: int = 0, **budget):
    budget = {"epochs": 8} | budget
    return train_network(
        copy_task_windows(), masked_cross_entropy, n_inputs=3, n_outputs=3,
        hidden=8, layers=2, fc=8, batch_size=16, lr=1e-2, seed=seed, **budget,
    )


def test_loss_falls_and_there_is_one_value_per_epoch():
    training = train()
    assert training.epochs == len(training.history) == 8
    assert training.steps == 8 * 5  # 77 windows in batches of 16
    assert training.history[-1] < 0.5 * training.history[0]
    assert training.best_epoch is None and training.scores == []


def test_min_steps_adds_epochs_until_the_step_budget_is_spent_and_max_epochs_caps_them():
    training = train(epochs=1, min_steps=12)
    assert training.epochs == 3 and training.steps == 15
    windows = copy_task_windows()
    capped = fit(new_network(3, 3, hidden=4, layers=1, fc=4, seed=0), lambda epoch: [windows.batch(torch.arange(8))],
                 masked_cross_entropy, lr=1e-2, epochs=1, min_steps=100, max_epochs=4)
    assert capped.epochs == 4 and capped.steps == 4


def test_annealing_lowers_the_learning_rate_along_a_half_cosine_over_max_epochs(monkeypatch):
    rates = []

    class Recording(torch.optim.Adam):
        def step(self, *args, **kwargs):
            rates.append(self.param_groups[0]["lr"])
            return super().step(*args, **kwargs)

    monkeypatch.setattr(torch.optim, "Adam", Recording)
    windows = copy_task_windows()
    fit(new_network(3, 3, hidden=4, layers=1, fc=4, seed=0), lambda epoch: [windows.batch(torch.arange(8))],
        masked_cross_entropy, lr=1e-2, epochs=4, max_epochs=4, anneal=True)
    np.testing.assert_allclose(rates, [1e-2 * (1 + np.cos(np.pi * e / 4)) / 2 for e in range(4)], rtol=1e-6)


def test_windows_drawn_afresh_every_epoch_see_the_epoch_and_the_network():
    seen = []

    def windows(epoch, net):
        seen.append((epoch, type(net).__name__))
        return copy_task_windows()

    train_network(windows, masked_cross_entropy, n_inputs=3, n_outputs=3, hidden=4, layers=1, fc=4,
                  epochs=3, batch_size=64, lr=1e-2, seed=0)
    assert seen == [(0, "RecurrentNet"), (1, "RecurrentNet"), (2, "RecurrentNet")]


def test_early_stopping_keeps_the_weights_of_the_best_validation_score():
    windows = copy_task_windows()
    net = new_network(3, 3, hidden=8, layers=1, fc=8, seed=0)
    scores = iter([1.0, 5.0, 2.0, 3.0, 4.0, 4.5])
    kept = {}

    def validate(current):
        score = next(scores)
        kept[score] = {k: v.clone() for k, v in current.state_dict().items()}
        return score

    def batches(epoch):
        yield windows.batch(torch.arange(len(windows)))

    training = fit(net, batches, masked_cross_entropy, lr=1e-2, epochs=6, validate=validate, eval_every=1)
    assert training.epochs == 6 and training.best_epoch == 2
    assert [s for _, s in training.scores] == [1.0, 5.0, 2.0, 3.0, 4.0, 4.5]
    for name, value in net.state_dict().items():
        assert torch.equal(value, kept[5.0][name]), name


def test_same_seed_same_weights_other_seed_other_weights():
    a, b, c = train(0).net, train(0).net, train(1).net
    for (name, wa), wb, wc in zip(a.state_dict().items(), b.state_dict().values(), c.state_dict().values()):
        assert torch.equal(wa, wb), name
    assert not torch.equal(a.fc.weight, c.fc.weight)


def test_global_random_state_and_thread_count_are_left_alone():
    threads = torch.get_num_threads()
    before = torch.get_rng_state()
    train()
    assert torch.equal(torch.get_rng_state(), before)
    assert torch.get_num_threads() == threads


def test_one_thread_restores_the_count_after_an_error():
    threads = torch.get_num_threads()
    with pytest.raises(RuntimeError), one_thread():
        assert torch.get_num_threads() == 1
        raise RuntimeError
    assert torch.get_num_threads() == threads


def _cpu_capability(environment: dict) -> str:
    code = "import stagetrack, torch; print(torch.backends.cpu.get_cpu_capability())"
    return subprocess.run([sys.executable, "-c", code], env=environment, capture_output=True, text=True, check=True).stdout.strip()


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="the kernels are pinned on x86-64")
def test_importing_stagetrack_pins_torch_to_the_same_cpu_kernels_on_every_x86_host():
    # Unpinned, an AVX-512 host trained other networks than an AVX2 one from the same data.
    unpinned = {k: v for k, v in os.environ.items() if k not in PINNED_KERNELS}
    assert _cpu_capability(unpinned) in ("AVX2", "DEFAULT")  # DEFAULT: a CPU without AVX2
    assert _cpu_capability(unpinned | {"ATEN_CPU_CAPABILITY": "default"}) == "DEFAULT"
