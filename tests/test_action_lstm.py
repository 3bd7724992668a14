"""The chained action LSTM: its inputs and targets, its read-out, and one network shared by all tasks."""

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.durations import fit_durations  # noqa: E402
from stagetrack.task import Task  # noqa: E402
from stagetrack.trackers.action_lstm import (  # noqa: E402
    ActionLSTM,
    chain_step,
    duration_features,
    initial_outputs,
    instance_inputs,
    instance_targets,
)
from stagetrack.trial import make_trial  # noqa: E402

# No waits before the trials here: a minute of null would be five times these trials' length.
SMALL = {"hidden": 16, "fc": 16, "window_s": 4.0, "wait_s": 0.0, "epochs": 20, "min_steps": 0, "lr": 1e-2, "batch_size": 64}
# The same actions, a longer sequence: the generic network must serve it untrained.
LONGER = Task(name="toy_longer", fps=5, actions={0: "null", 1: "a", 2: "b"}, steps=[0, 1, 2, 1, 2, 1, 0])


def scripted(task: Task, name: str, rng: np.random.Generator):
    return make_trial(task, name, np.concatenate([np.full(rng.integers(6, 16), a) for a in task.step_actions]), fps=5)


@pytest.mark.parametrize(
    ("started", "completed", "step"),
    [
        ([1, 1, 1, 0, 0], [1, 1, 0, 0, 0], 2),  # the last started, not completed
        ([1, 1, 0, 0, 0], [1, 1, 0, 0, 0], 2),  # none in progress: the one after the last completed
        ([1, 1, 1, 1, 1], [1, 1, 1, 1, 1], 4),  # all completed: clipped to the last step
        ([0, 0, 0, 0, 0], [0, 0, 0, 0, 0], 0),
        ([1, 0, 1, 0, 0], [0, 0, 0, 0, 0], 2),  # out of order: the last one in progress wins
    ],
)
def test_read_out(started, completed, step):
    assert chain_step(np.array(started, bool), np.array(completed, bool)) == step


def test_inputs_show_the_previous_instance_one_frame_late_or_up_to_a_lead_early(nn_toy):
    task, trials = nn_toy
    trial = trials[0]
    fitted = fit_durations(task, trials)
    targets = instance_targets(trial.steps, np.arange(task.n_steps))
    inputs = instance_inputs(task, trial.steps, fitted, trial.ideal_actions, np.zeros(task.n_steps, np.int64))
    assert inputs.shape == (trial.n_frames, task.n_steps, 5) and targets.shape == (trial.n_frames, task.n_steps, 2)
    np.testing.assert_array_equal(targets[:, 2, 0], trial.steps >= 2)
    np.testing.assert_array_equal(targets[:, 2, 1], trial.steps > 2)
    # Without a lead, instance i reads instance i - 1's ground truth one frame earlier ...
    np.testing.assert_array_equal(inputs[1:, 1:, 3:], targets[:-1, :-1])
    # ... the first instance reads a virtual one, started and completed ...
    assert (inputs[:, 0, 3:] == 1).all()
    # ... and before the first frame the trial is in step 0, as at inference.
    np.testing.assert_array_equal(inputs[0, 1:, 3:], initial_outputs(task.n_steps)[:-1])
    np.testing.assert_array_equal(inputs[:, :, 0], trial.ideal_actions[:, None] == task.step_actions[None, :])
    # A lead of 3 frames for instance 2 shows instance 1 three frames ahead of that (clipped at the end).
    lead = np.array([0, 0, 3, 0, 0])
    early = instance_inputs(task, trial.steps, fitted, trial.ideal_actions, lead)
    np.testing.assert_array_equal(early[1:-3, 2, 3:], targets[3:-1, 1])
    np.testing.assert_array_equal(early[:, 3, 3:], inputs[:, 3, 3:])
    # So the previous instance's completion no longer gives this instance's start away: here it
    # is shown two frames before the start (three of lead, less the frame of lag).
    started = int(np.flatnonzero(targets[:, 2, 0])[0])
    assert early[started - 2, 2, 4] == 1 and targets[started - 2, 2, 0] == 0 and early[started - 3, 2, 4] == 0


def test_durations_enter_as_log1p_seconds(nn_toy):
    task, trials = nn_toy
    fitted = fit_durations(task, trials)
    seconds = np.stack([fitted.mean_s, fitted.std_s], 1)
    np.testing.assert_allclose(np.expm1(duration_features(fitted)), seconds, rtol=1e-6)
    assert instance_targets(np.array([1]), np.arange(-1, 3)).tolist() == [[[1, 1], [1, 1], [1, 0], [0, 0]]]


def test_it_learns_a_small_task_and_serves_another_without_retraining(nn_toy):
    task, trials = nn_toy
    rng = np.random.default_rng(5)
    longer = [scripted(LONGER, f"longer-{i}", rng) for i in range(16)]
    train = trials[:36] + longer[:12]
    tracker = ActionLSTM(fit_durations(task, trials[:36]), **SMALL).fit(train)
    assert tracker.model_.lstm.input_size == 5 and tracker.model_.out.out_features == 2
    assert len(tracker.train_names_) == 48  # the trials of every task
    accuracy = np.mean([np.mean(tracker.predict(t.ideal_actions) == t.steps) for t in trials[36:]])
    assert accuracy > 0.9

    # The longer task's tracker gets the network trained above, not a new training.
    sibling = ActionLSTM(fit_durations(LONGER, longer[:12]), **SMALL).fit(train)
    for a, b in zip(tracker.model_.parameters(), sibling.model_.parameters()):
        assert torch.equal(a, b)
    assert sibling.model_ is not tracker.model_
    steps = sibling.predict(longer[12].ideal_actions)
    assert steps.max() < LONGER.n_steps and np.mean(steps == longer[12].steps) > 0.8
