"""The task LSTM: one network per task, trained on that task's trials, learns a small task."""

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.durations import fit_durations  # noqa: E402
from stagetrack.errors import DataError  # noqa: E402
from stagetrack.task import Task  # noqa: E402
from stagetrack.trackers.task_lstm import TaskLSTM  # noqa: E402
from stagetrack.trial import make_trial  # noqa: E402

SMALL = {"hidden": 16, "fc": 16, "window_s": 4.0, "epochs": 20, "min_steps": 0, "lr": 1e-2, "batch_size": 32}


def test_the_network_maps_actions_to_steps(nn_toy):
    task, trials = nn_toy
    tracker = TaskLSTM(fit_durations(task, trials[:4]), hidden=6, fc=4, epochs=1, min_steps=0).fit(trials[:4])
    assert tracker.model_.lstm.input_size == task.n_actions and tracker.model_.lstm.num_layers == 2
    assert tracker.model_(torch.zeros(2, 9, task.n_actions)).shape == (2, 9, task.n_steps)
    assert len(tracker.history_) == 1


def test_it_learns_a_small_task_from_noisy_ideal_input(nn_toy):
    task, trials = nn_toy
    train, test = trials[:36], trials[36:]
    tracker = TaskLSTM(fit_durations(task, train), **SMALL).fit(train)
    accuracy = np.mean([np.mean(tracker.predict(t.ideal_actions) == t.steps) for t in test])
    assert accuracy > 0.9
    assert tracker.history_[-1] < 0.5 * tracker.history_[0]


def test_it_trains_on_its_own_task_only(nn_toy):
    task, trials = nn_toy
    other_task = Task(name="other", fps=5, actions={0: "null", 3: "c"}, steps=[0, 3, 0])
    other = make_trial(other_task, "other-0", np.array([0] * 5 + [1] * 20 + [0] * 5), fps=5)
    tracker = TaskLSTM(fit_durations(task, trials[:3]), hidden=6, fc=4, epochs=1, min_steps=0).fit([other, *trials[:3]])
    assert tracker.train_names_ == sorted(t.name for t in trials[:3])
    with pytest.raises(DataError, match="none of the 1 training trials is usable for task 'toy_nn'"):
        TaskLSTM(fit_durations(task, trials[:3]), epochs=1).fit([other])
