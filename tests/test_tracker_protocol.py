"""Every registered online tracker keeps the protocol: causal, in range, restorable, batch = online."""

import copy
import json
import math

import numpy as np
import pytest

from stagetrack.errors import DataError

from nettools import NEURAL, assert_changes_step, randomize
from stagetrack.durations import fit_durations
from stagetrack.observations import add_noise
from stagetrack.task import Task
from stagetrack.trackers import TRACKERS, make_tracker, tracker_class
from stagetrack.trial import make_trial

# Action ids equal action indices here; action 2 repeats, as HA4M's do.
TASK = Task(name="toy", actions={0: "null", 1: "a", 2: "b", 3: "c"}, steps=[0, 1, 2, 2, 3, 1, 0], fps=10)


def scripted_actions(rng: np.random.Generator) -> np.ndarray:
    """One run per core step, 8-20 frames each, with null gaps of 0-4 frames and null at both ends."""
    parts = [np.zeros(rng.integers(3, 8), np.int64)]
    for action in TASK.step_actions[1:-1]:
        parts += [np.full(rng.integers(8, 20), action), np.zeros(rng.integers(0, 4), np.int64)]
    parts.append(np.zeros(rng.integers(3, 8), np.int64))
    return np.concatenate(parts)


RNG = np.random.default_rng(0)
TRIALS = [make_trial(TASK, f"toy-{i}", scripted_actions(RNG), fps=TASK.fps) for i in range(6)]
FITTED = fit_durations(TASK, TRIALS[:4])
TEST_TRIAL = TRIALS[4]
# Trackers that learn, at a size that trains in a moment: these tests check the protocol only.
TINY = {"hidden": 8, "layers": 1, "fc": 8}
PARAMS = {
    "task-lstm": TINY | {"epochs": 1, "min_steps": 0},
    "action-lstm": TINY | {"epochs": 1, "min_steps": 0, "wait_s": 0.0},
    "trial-lstm": TINY | {"max_epochs": 1},
}
OBSERVATIONS = add_noise(TEST_TRIAL.ideal_actions, TASK.n_actions, 0.1, np.random.default_rng(1))


def _online(name: str) -> bool:
    """Whether method ``name`` decodes causally; a tracker whose module needs torch counts as online."""
    try:
        return tracker_class(name).online
    except ModuleNotFoundError as error:
        if error.name != "torch":
            raise
        return True


# The protocol is the online trackers' (hmm-viterbi, offline, is tested in test_hmm.py).
ONLINE = [name for name in sorted(TRACKERS) if _online(name)]


def online_tracker(name: str):
    """A fitted tracker of method ``name``, or a skip when it needs torch and torch is not installed."""
    try:
        tracker = make_tracker(name, FITTED, **PARAMS.get(name, {})).fit(TRIALS[:4])
    except ModuleNotFoundError as error:
        if error.name == "torch":
            pytest.importorskip("torch")
        raise
    if name in NEURAL:
        randomize(tracker)
    return tracker


# Module scope: trackers that learn are fitted once; every test starts its runs from a reset.
@pytest.fixture(scope="module", params=ONLINE)
def tracker(request):
    tracker = online_tracker(request.param)
    assert_changes_step(tracker, OBSERVATIONS)
    return tracker


def run(tracker, observations) -> np.ndarray:
    tracker.reset()
    return np.array([tracker.update(o) for o in observations])


def test_outputs_are_steps_of_the_task(tracker):
    steps = run(tracker, OBSERVATIONS)
    assert steps.dtype.kind == "i"
    assert steps.min() >= 0 and steps.max() < TASK.n_steps


def test_outputs_do_not_depend_on_later_frames(tracker):
    cut = len(OBSERVATIONS) // 2
    changed = OBSERVATIONS.copy()
    changed[cut:] = np.random.default_rng(2).integers(0, TASK.n_actions, len(OBSERVATIONS) - cut)
    original, altered = run(tracker, OBSERVATIONS), run(tracker, changed)
    np.testing.assert_array_equal(altered[:cut], original[:cut])


@pytest.mark.parametrize("cut", [5, 23, 41, 67, 90])
def test_state_survives_json_and_another_tracker(tracker, cut):
    uninterrupted = run(tracker, OBSERVATIONS)
    run(tracker, OBSERVATIONS[:cut])
    snapshot = json.loads(json.dumps(tracker.get_state()))
    # Wander off, so that restoring has something to undo.
    run(tracker, np.random.default_rng(cut).integers(0, TASK.n_actions, cut + 1))
    tracker.set_state(snapshot)
    resumed = [tracker.update(o) for o in OBSERVATIONS[cut:]]
    np.testing.assert_array_equal(resumed, uninterrupted[cut:])

    fresh = copy.deepcopy(tracker)
    fresh.reset()
    fresh.set_state(snapshot)
    np.testing.assert_array_equal([fresh.update(o) for o in OBSERVATIONS[cut:]], uninterrupted[cut:])


def test_set_state_names_missing_fields(tracker):
    with pytest.raises(ValueError, match="state lacks"):
        tracker.set_state({})


def numeric(value) -> bool:
    """A float, or a non-empty (nested) list of numbers."""
    return isinstance(value, float) or (isinstance(value, list) and np.asarray(value, dtype=object).size > 0
                                        and np.asarray(value).dtype.kind in "if")


def damaged(value, number: float):
    """``value`` with its first number replaced by ``number``."""
    if isinstance(value, float):
        return number
    array = np.array(value, dtype=np.float64)
    array.flat[0] = number
    return array.tolist()


def test_a_state_that_does_not_fit_is_refused_and_changes_nothing(tracker):
    run(tracker, OBSERVATIONS[:30])
    snapshot = json.loads(json.dumps(tracker.get_state()))
    wrong = [None, snapshot | {"bogus": 1}, snapshot | {"step_": "x"}]
    wrong += [snapshot | {field: "x"} for field in tracker.state_fields]
    # A 1-D array one longer than the task's: the state of another task.
    wrong += [snapshot | {field: value + [0.0]} for field, value in snapshot.items()
              if isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value)]
    # A damaged snapshot: a NaN in any field of numbers, a negative time or probability.
    wrong += [snapshot | {field: damaged(value, math.nan)} for field, value in snapshot.items() if numeric(value)]
    wrong += [snapshot | {field: damaged(value, -1.0)} for field in tracker.nonnegative_fields if numeric(value := snapshot[field])]
    for state in wrong:
        with pytest.raises(DataError, match="state"):
            tracker.set_state(state)
        assert tracker.get_state() == snapshot, f"a refused state changed the tracker: {state}"


def test_one_hot_soft_input_equals_hard_input(tracker):
    one_hot = np.eye(TASK.n_actions)[OBSERVATIONS]
    np.testing.assert_array_equal(run(tracker, one_hot), run(tracker, OBSERVATIONS))


def test_predict_equals_updates_after_reset(tracker):
    run(tracker, OBSERVATIONS[::-1])
    online = run(tracker, OBSERVATIONS)
    tracker.update(3)  # predict must start from a reset, not from where the tracker stands
    np.testing.assert_array_equal(tracker.predict(OBSERVATIONS), online)


class TensorLike:
    """Looks like a vector of the task's size to a quick test (a torch tensor does), but is not an ndarray."""

    ndim = 1
    shape = (4,)

    def __len__(self):
        return 4

    def argmax(self):
        return 0

    def item(self):
        return 0.25


# hmm's own arithmetic meets an infinity (inf * 0) before its total test refuses it; numpy warns.
@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize(
    ("observation", "message"),
    [
        (TASK.n_actions, r"observation 4 is not an action index of task 'toy' \(expected 0..3; map dataset class ids"),
        (-1, r"observation -1 is not an action index"),
        (np.int64(7), r"observation 7 is not an action index"),
        (np.array([0.5, 0.5]), r"observation is a vector of shape \(2,\), expected an action index 0..3 or 4 prob"),
        (np.array([0.5, np.nan, 0.2, 0.3]), r"soft observation holds NaN"),
        (np.array([0.5, 0.2, 0.3, np.nan]), r"soft observation holds NaN"),
        (np.array([0.5, 0.2, np.inf, 0.3]), r"soft observation holds NaN(,| or) infinite"),
        (np.array([0.5, 0.2, -np.inf, 0.3]), r"soft observation holds NaN(,| or) infinite"),
        (np.array([]), r"observation is a vector of shape \(0,\)"),
        (np.full((1, 4), 0.25), r"observation is a vector of shape \(1, 4\)"),
        (np.full((4, 1), 0.25), r"observation is a vector of shape \(4, 1\)"),
        (np.full((4, 2), 0.125), r"observation is a vector of shape \(4, 2\)"),
        ("a", r"observation is str, expected an action index"),
        (np.array([0.5, "x", 0.2, 0.3], dtype=object), r"soft observation holds values that are not numbers"),
        ([0.5, None, 0.2, 0.3], r"soft observation holds NaN"),  # None reads as NaN
        (True, r"observation is bool"),
        (TensorLike(), r"observation is TensorLike, expected an action index"),
    ],
)
def test_update_rejects_what_is_not_an_observation_of_the_task(tracker, observation, message):
    tracker.reset()
    with pytest.raises(DataError, match=message):
        tracker.update(observation)


def test_update_takes_numpy_integers_lists_and_float32_vectors(tracker):
    first = run(tracker, OBSERVATIONS[:20])
    tracker.reset()
    np.testing.assert_array_equal([tracker.update(np.int32(o)) for o in OBSERVATIONS[:20]], first)
    tracker.reset()
    np.testing.assert_array_equal([tracker.update(list(np.eye(4)[o])) for o in OBSERVATIONS[:20]], first)
    tracker.reset()
    np.testing.assert_array_equal([tracker.update(np.eye(4, dtype=np.float32)[o]) for o in OBSERVATIONS[:20]], first)


def test_estimate_reports_the_current_step(tracker):
    tracker.reset()
    for o in OBSERVATIONS[:30]:
        step = tracker.update(o)
        estimate = tracker.estimate()
        assert estimate.step == step
        if estimate.confidence is not None:
            assert 0.0 <= estimate.confidence <= 1.0
    estimates = tracker.predict_estimates(OBSERVATIONS)
    np.testing.assert_array_equal(estimates.steps, run(tracker, OBSERVATIONS))


def test_a_tracker_used_before_fit_works_or_says_so_in_one_line(tracker):
    unfitted = make_tracker(tracker.name, FITTED, **PARAMS.get(tracker.name, {}))
    try:
        unfitted.reset()
    except DataError as error:
        # A tracker that must be fitted says so on every call that would start or read a trial.
        fitted_state = tracker.get_state()
        for call in (unfitted.reset, lambda: unfitted.predict(OBSERVATIONS[:5]),
                     lambda: unfitted.predict_estimates(OBSERVATIONS[:5]), lambda: unfitted.update(1),
                     unfitted.get_state, lambda: unfitted.set_state(fitted_state)):
            with pytest.raises(DataError, match=r"call fit\(\)") as raised:
                call()
            assert "\n" not in str(raised.value)
        assert "call fit()" in str(error)
        return
    # One that needs no fit works from its constructor on.
    assert unfitted.update(1) in range(TASK.n_steps)
    assert unfitted.get_state()["step_"] in range(TASK.n_steps)
