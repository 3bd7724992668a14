"""Counting repeated steps: what 5 s windows from a zero state cannot learn, and every network trained on the trial as it runs can.

The task has four identical repeated steps (pick up a leg, spin it; four times, as the Lack
tables' legs) in trials of about a minute, twelve times the 5 s window. A network trained on
windows from a zero state sees leg 1 and leg 4 alike and fails; the trial LSTM (whole trials) and
the paper's two networks trained in carried chunks (their default state handling for the action
LSTM, ``window_state="stream"``) must count. Tiny networks keep the test fast.
"""

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.durations import fit_durations  # noqa: E402
from stagetrack.task import Task  # noqa: E402
from stagetrack.trackers import make_tracker  # noqa: E402
from stagetrack.trial import make_trial  # noqa: E402

LEGS = Task(
    name="four_legs", fps=2, actions={0: "null", 1: "pick leg", 2: "spin leg", 3: "flip"},
    steps=[0, 1, 2, 1, 2, 1, 2, 1, 2, 3, 0],
)
SMALL = {"hidden": 12, "fc": 12, "layers": 1}
# Budgets with a margin: on the host where they were chosen each network passed with at least
# eleven of twelve seeds. CPUs round differently, so which seed fails moves from host to host
# (seed 0 of task-lstm and action-lstm failed on one host and passed on two others); the test
# therefore trains three seeds and asks two of them to count, so that it tests the network and
# not the host's rounding of one seed.
SEEDS = (0, 1, 2)
COUNTING = {
    "trial-lstm": SMALL | {"hidden": 16, "rate_hz": 2.0, "max_epochs": 60, "lr": 2e-2, "batch_size": 2},
    "task-lstm": SMALL | {"window_state": "stream", "epochs": 200, "min_steps": 0, "lr": 1e-2, "batch_size": 16},
    "action-lstm": SMALL | {"epochs": 80, "min_steps": 0, "lr": 5e-3},
}


@pytest.fixture(scope="module")
def legs():
    """Ten training, two validation and six test trials; every step lasts 3-6 s."""
    rng = np.random.default_rng(0)
    trials = [
        make_trial(LEGS, f"legs-{i}", np.concatenate([np.full(rng.integers(6, 13), a) for a in LEGS.step_actions]), LEGS.fps)
        for i in range(18)
    ]
    return fit_durations(LEGS, trials[:10]), trials[:10], trials[10:12], trials[12:]


def accuracy(tracker, trials) -> float:
    return float(np.mean([np.mean(tracker.predict(t.ideal_actions) == t.steps) for t in trials]))


def test_the_trials_are_long_and_the_legs_look_alike(legs):
    _, train, _, test = legs
    assert min(t.n_frames for t in train + test) / LEGS.fps > 40  # seconds, against 5 s windows
    assert LEGS.step_actions[1] == LEGS.step_actions[7] and LEGS.step_actions[2] == LEGS.step_actions[8]


def test_windows_from_a_zero_state_cannot_count(legs):
    fitted, train, validation, test = legs
    params = SMALL | {"epochs": 10, "min_steps": 0, "lr": 2e-2, "batch_size": 64}
    tracker = make_tracker("task-lstm", fitted, **params).fit(train, validation)
    assert accuracy(tracker, test) < 0.65
    # What a window shows it learns: the action of the true step, on most frames. What it misses is which leg.
    actions = np.asarray(LEGS.step_actions)
    predicted = np.concatenate([actions[tracker.predict(t.ideal_actions)] for t in test])
    assert np.mean(predicted == np.concatenate([actions[t.steps] for t in test])) > 0.8


def counts(tracker, test) -> bool:
    """Right on more than 80 % of the frames, and legs 2-4 told apart from leg 1: every leg step
    predicted on more than half of the frames where it is true."""
    predicted = np.concatenate([tracker.predict(t.ideal_actions) for t in test])
    truth = np.concatenate([t.steps for t in test])
    return accuracy(tracker, test) > 0.8 and all(np.mean(predicted[truth == step] == step) > 0.5 for step in range(1, 9))


@pytest.mark.parametrize("method", list(COUNTING))
def test_every_network_trained_on_the_trial_as_it_runs_counts(method, legs):
    fitted, train, validation, test = legs
    counted = {seed: counts(make_tracker(method, fitted, **COUNTING[method], random_state=seed).fit(train, validation), test)
               for seed in SEEDS}
    assert sum(counted.values()) >= 2, f"{method} counts with seeds {[s for s, ok in counted.items() if ok]} only"


def test_the_action_lstm_does_not_run_ahead_on_a_minute_of_null(legs):
    fitted, train, validation, _ = legs
    tracker = make_tracker("action-lstm", fitted, **COUNTING["action-lstm"]).fit(train, validation)
    steps = tracker.predict(np.zeros(int(60 * LEGS.fps), dtype=np.int64))
    assert steps.max() == 0
