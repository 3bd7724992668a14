"""What the neural trackers share: causal online use (both inference modes of the paper's two), state, saving, seeding."""

import json
import pickle

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from nettools import assert_changes_step, randomize  # noqa: E402
from stagetrack.durations import fit_durations  # noqa: E402
from stagetrack.errors import DataError  # noqa: E402
from stagetrack.observations import add_noise  # noqa: E402
from stagetrack.task import Task  # noqa: E402
from stagetrack.trackers import make_tracker, tracker_class  # noqa: E402
from stagetrack.trackers.action_lstm import forget_trained_networks  # noqa: E402

WINDOWED = {"hidden": 8, "fc": 8, "epochs": 2, "min_steps": 0, "window_s": 4.0, "lr": 1e-2, "batch_size": 64}
TINY = {
    "task-lstm": WINDOWED,
    "action-lstm": WINDOWED | {"wait_s": 0.0},
    "trial-lstm": {"hidden": 8, "fc": 8, "max_epochs": 3, "rate_hz": 2.5, "batch_size": 4, "lr": 1e-2},
}
METHODS = list(TINY)
PAPER = ["task-lstm", "action-lstm"]
MODES = [(m, "stream") for m in METHODS] + [(m, "window") for m in PAPER]


@pytest.fixture(scope="module")
def toy(nn_toy):
    task, trials = nn_toy
    train = trials[:12]
    test = trials[40]
    observations = add_noise(test.ideal_actions, task.n_actions, 0.2, np.random.default_rng(1))
    return fit_durations(task, train), train, observations


def tiny(method: str, **params):
    """Tiny settings of a method (and ``inference`` only where the method has it)."""
    if params.get("inference") == "stream" and method not in PAPER:
        params.pop("inference")
    return TINY[method] | params


@pytest.fixture(scope="module", params=MODES, ids="-".join)
def tracker(request, toy):
    method, inference = request.param
    fitted, train, _ = toy
    tracker = make_tracker(method, fitted, **tiny(method, inference=inference)).fit(train)
    randomize(tracker)
    assert_changes_step(tracker, toy[2])
    return tracker


def run(tracker, observations) -> np.ndarray:
    tracker.reset()
    return np.array([tracker.update(o) for o in observations])


def test_outputs_up_to_a_frame_ignore_later_frames(tracker, toy):
    observations = toy[2]
    cut = len(observations) // 2
    changed = observations.copy()
    changed[cut:] = (changed[cut:] + 1) % tracker.task.n_actions
    np.testing.assert_array_equal(run(tracker, changed)[:cut], run(tracker, observations)[:cut])


def test_window_mode_equals_stream_mode_until_the_window_is_full(toy):
    fitted, train, observations = toy
    for method in PAPER:
        stream = make_tracker(method, fitted, **TINY[method]).fit(train)
        window = make_tracker(method, fitted, inference="window", **TINY[method]).fit(train)
        randomize(stream)
        randomize(window)
        full = window.window_frames
        assert full == 20
        by_window, by_stream = window.predict(observations), stream.predict(observations)
        np.testing.assert_array_equal(by_window[:full], by_stream[:full])
        # Once the window drops its first frame, the two see different inputs.
        assert (by_window[full:] != by_stream[full:]).any()


@pytest.mark.parametrize("cut", [3, 25, 40])
def test_state_survives_json_and_restores_into_another_tracker(tracker, toy, cut):
    fitted, train, observations = toy
    uninterrupted = run(tracker, observations)
    run(tracker, observations[:cut])
    snapshot = json.loads(json.dumps(tracker.get_state()))
    run(tracker, observations[::-1])
    tracker.set_state(snapshot)
    np.testing.assert_array_equal([tracker.update(o) for o in observations[cut:]], uninterrupted[cut:])

    other = make_tracker(tracker.name, fitted, **tiny(tracker.name, **tracker.inference_settings())).fit(train)
    randomize(other)
    other.set_state(snapshot)
    np.testing.assert_array_equal([other.update(o) for o in observations[cut:]], uninterrupted[cut:])


def test_state_holds_the_hidden_state_and_what_is_held_of_the_inputs_as_nested_lists(tracker, toy):
    run(tracker, toy[2][:31])
    state = tracker.get_state()
    assert set(tracker.state_fields) <= set(state)
    hidden = state["lstm_state"]
    assert len(hidden) == tracker.layers and len(hidden[0]) == 2
    assert np.shape(hidden[0][0]) == (tracker.n_streams, tracker.hidden)
    if tracker.name in PAPER:
        held = 20 if tracker.inference == "window" else 0  # only the window mode keeps past inputs
        assert np.shape(state["window"])[:2] == (tracker.n_streams, held)
    else:
        # Blocks of 2 frames at 2.5 Hz and 5 fps: the 31st frame waits in an open block.
        assert state["block_count"] == 1 and sum(state["block_sum"]) == 1


def test_one_hot_soft_input_equals_hard_input(tracker, toy):
    observations = toy[2]
    one_hot = np.eye(tracker.task.n_actions)[observations]
    np.testing.assert_array_equal(run(tracker, one_hot), run(tracker, observations))


def test_a_pickled_tracker_runs_on(tracker, toy):
    observations = toy[2]
    expected = run(tracker, observations)
    run(tracker, observations[:10])
    copy = pickle.loads(pickle.dumps(tracker))
    np.testing.assert_array_equal([copy.update(o) for o in observations[10:]], expected[10:])


@pytest.mark.parametrize("method", METHODS)
def test_same_seed_same_predictions_other_seed_other_network(method, toy):
    fitted, train, observations = toy
    runs = []
    for seed in (0, 0, 1):
        forget_trained_networks()  # the action network would otherwise be reused, not retrained
        tracker = make_tracker(method, fitted, random_state=seed, **TINY[method]).fit(train)
        runs.append((tracker.predict(observations), tracker.model_.fc.weight.detach().clone(), tracker.history_))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert torch.equal(runs[0][1], runs[1][1]) and runs[0][2] == runs[1][2]
    assert not torch.equal(runs[0][1], runs[2][1])


@pytest.mark.parametrize("method", METHODS)
def test_save_and_load_give_an_identical_tracker(method, toy, nn_toy, tmp_path):
    fitted, train, observations = toy
    tracker = make_tracker(method, fitted, **TINY[method]).fit(train, validation=nn_toy[1][44:])
    path = tracker.save(tmp_path / "model.pt", data_dir="/data/here", split_seed=3)
    loaded = tracker_class(method).load(path, fitted)
    np.testing.assert_array_equal(loaded.predict(observations), tracker.predict(observations))
    assert loaded.get_params() == tracker.get_params()
    assert loaded.history_ == tracker.history_ and loaded.train_names_ == tracker.train_names_
    assert loaded.validation_ == tracker.validation_ and loaded.steps_ == tracker.steps_ > 0

    sidecar = json.loads((tmp_path / "model.json").read_text())
    assert sidecar["method"] == method and sidecar["task"] == "toy_nn" and sidecar["n_steps"] == 5
    assert sidecar["train_names"] == sorted(t.name for t in train)
    assert sidecar["data_dir"] == "/data/here" and sidecar["split_seed"] == 3 and sidecar["random_state"] == 0
    assert set(sidecar["versions"]) == {"stagetrack", "torch", "numpy"}
    assert sidecar["validation"]["n_trials"] == 4
    assert sidecar["epochs"] == len(sidecar["history"]) == len(tracker.history_)
    assert sidecar["steps"] == tracker.steps_ and sidecar["best_epoch"] == tracker.best_epoch_


def test_loading_may_change_the_inference_mode_only(toy, tmp_path):
    fitted, train, observations = toy
    tracker = make_tracker("task-lstm", fitted, **WINDOWED).fit(train)
    path = tracker.save(tmp_path / "model.pt")
    window = tracker_class("task-lstm").load(path, fitted, inference="window")
    assert window.inference == "window" and window.get_params()["epochs"] == WINDOWED["epochs"]
    with pytest.raises(DataError, match=r"\[.epochs.\] cannot be changed on loading a saved task-lstm: they are its fit.s \(loading can change: inference\)"):
        tracker_class("task-lstm").load(path, fitted, epochs=3)


def test_loading_checks_the_method_and_the_file(toy, tmp_path):
    fitted, train, _ = toy
    path = make_tracker("task-lstm", fitted, **WINDOWED).fit(train).save(tmp_path / "model.pt")
    with pytest.raises(DataError, match="'method' is 'task-lstm', expected 'action-lstm'"):
        tracker_class("action-lstm").load(path, fitted)
    garbage = tmp_path / "garbage.pt"
    garbage.write_text("not a checkpoint")
    with pytest.raises(DataError, match="garbage.pt: not a stagetrack checkpoint"):
        tracker_class("task-lstm").load(garbage, fitted)
    with pytest.raises(DataError, match="cannot read checkpoint"):
        tracker_class("task-lstm").load(tmp_path / "missing.pt", fitted)


@pytest.mark.parametrize("method", ["task-lstm", "trial-lstm"])
def test_a_per_task_network_serves_only_its_own_task(method, toy, tmp_path):
    fitted, train, _ = toy
    path = make_tracker(method, fitted, **TINY[method]).fit(train).save(tmp_path / "model.pt")
    other = Task(name="other", fps=5, actions={0: "null", 1: "a", 2: "b"}, steps=[0, 1, 2, 1, 0])
    with pytest.raises(DataError, match="'task' is 'toy_nn', expected 'other'"):
        tracker_class(method).load(path, fitted.model_copy(update={"task": other}))


@pytest.mark.parametrize("method", METHODS)
def test_unfitted_trackers_are_named(method, toy):
    with pytest.raises(DataError, match="call fit"):
        make_tracker(method, toy[0]).reset()


@pytest.mark.parametrize("method", PAPER)
def test_bad_parameters_are_named(method, toy):
    with pytest.raises(DataError, match="'inference' is 'batch'"):
        make_tracker(method, toy[0], inference="batch")
    with pytest.raises(DataError, match="'window_state' is 'warm'"):
        make_tracker(method, toy[0], window_state="warm")


@pytest.mark.parametrize("method, name, value, expected", [
    ("task-lstm", "hidden", 0, "an integer >= 1"),
    ("task-lstm", "layers", 1.5, "an integer >= 1"),
    ("task-lstm", "batch_size", 0, "an integer >= 1"),
    ("task-lstm", "lr", -1, "a number > 0"),
    ("task-lstm", "noise", 1.2, r"a number in \[0, 1\]"),
    ("action-lstm", "epochs", 0, "an integer >= 1"),
    ("action-lstm", "wait_s", -1, "a number >= 0"),
    ("trial-lstm", "lr", "abc", "a number > 0"),
    ("trial-lstm", "rate_hz", 0, "a number > 0"),
    ("trial-lstm", "recognizer_share", 2, r"a number in \[0, 1\]"),
])
def test_a_parameter_out_of_range_is_one_line_naming_it(method, name, value, expected, toy):
    # Before the check, torch found these during training, as a traceback.
    with pytest.raises(DataError, match=f"{method}: parameter '{name}' must be {expected}, got {value!r}"):
        make_tracker(method, toy[0], **{name: value})
