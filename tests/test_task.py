"""Tasks: the built-in definitions of the paper's Table I and validation of user task files."""

import json
from importlib import resources

import numpy as np
import pytest
import yaml

from stagetrack.errors import DataError
from stagetrack.task import builtin_task_names, load_task

TABLE_I = {
    "ha4m_gear_train": (19, 13, [0, 1, 2, 2, 2, 3, 3, 3, 4, 5, 6, 7, 8, 9, 10, 11, 11, 12, 0]),
    "lack_coffee_table": (13, 6, [0, 21, 31, 21, 31, 21, 31, 21, 31, 7, 23, 5, 0]),
    "lack_side_table": (11, 4, [0, 21, 31, 21, 31, 21, 31, 21, 31, 7, 0]),
    "lack_tv_bench": (13, 6, [0, 21, 31, 21, 31, 21, 31, 21, 31, 7, 23, 5, 0]),
}


@pytest.mark.parametrize("name", sorted(TABLE_I))
def test_builtin_tasks_match_the_paper(name):
    task = load_task(name)
    n_steps, n_actions, steps = TABLE_I[name]
    assert (task.n_steps, task.n_actions, task.steps) == (n_steps, n_actions, steps)
    assert task.action_names[0] in {"N/A", "NA"}
    assert [task.action_ids[i] for i in task.step_actions] == steps


def test_builtin_names():
    assert builtin_task_names() == sorted(TABLE_I)


def test_dataset_ids_outside_the_task_map_to_null():
    task = load_task("lack_side_table")
    assert task.action_index(np.array([0, 7, 21, 31, 5, 17])).tolist() == [0, 1, 2, 3, 0, 0]


def test_class_probabilities_are_conditioned_on_the_task_or_their_outside_classes_summed_into_null():
    task = load_task("lack_side_table")  # actions: 0 NA, 7 flip table, 21 pick up leg, 31 spin leg
    probs = np.zeros((3, 33))
    probs[0, [0, 5, 21, 31]] = [0.1, 0.5, 0.3, 0.1]  # class 5 is outside the task
    probs[1, 17] = 1.0  # all of it outside the task
    probs[2, [7, 31]] = [0.25, 0.75]
    np.testing.assert_allclose(task.action_probabilities(probs), [[0.2, 0, 0.6, 0.2], [0.25] * 4, [0, 0.25, 0, 0.75]])
    np.testing.assert_allclose(task.action_probabilities(probs, "null"), [[0.6, 0, 0.3, 0.1], [1, 0, 0, 0], [0, 0.25, 0, 0.75]])


def test_one_frames_class_probabilities_give_one_vector_that_a_tracker_takes():
    from stagetrack.durations import fit_durations
    from stagetrack.trackers import make_tracker
    from stagetrack.trial import make_trial

    task = load_task("lack_side_table")
    frame = np.zeros(33)
    frame[[0, 5, 21, 31]] = [0.1, 0.5, 0.3, 0.1]
    vector = task.action_probabilities(frame)
    np.testing.assert_allclose(vector, [0.2, 0, 0.6, 0.2])
    np.testing.assert_array_equal(vector, task.action_probabilities(frame[None])[0])
    trial = make_trial(task, "scripted", np.repeat([0, 2, 3, 2, 3, 2, 3, 2, 3, 1, 0], 30), task.fps)
    tracker = make_tracker("baseline", fit_durations(task, [trial]))
    tracker.reset()
    # Its most probable action is pick up leg (index 2), step 1's: three frames of it move on.
    assert [tracker.update(vector) for _ in range(4)] == [0, 0, 1, 1]


@pytest.mark.parametrize(
    ("probs", "outside", "message"),
    [
        (np.ones((2, 20)), "drop", r"where: expected \(n_classes,\) or \(frames, n_classes\) probabilities with a column for class id 31"),
        (np.ones((2, 3, 33)), "drop", r"got shape \(2, 3, 33\)"),
        (np.ones(5), "drop", r"got shape \(5,\)"),
        ("abc", "drop", r"where: expected an array of probabilities, got str"),
        (np.full((2, 33), np.nan), "drop", r"where: expected finite, non-negative probabilities"),
        (np.ones((2, 33)), "keep", r"where: classes outside the task must be one of drop, null, got 'keep'"),
    ],
)
def test_bad_class_probabilities_are_one_line_naming_where_they_came_from(probs, outside, message):
    with pytest.raises(DataError, match=message):
        load_task("lack_side_table").action_probabilities(probs, outside, where="where")


def test_one_class_id_maps_to_an_int_that_a_tracker_takes():
    from stagetrack.durations import fit_durations
    from stagetrack.trackers import make_tracker
    from stagetrack.trial import make_trial

    task = load_task("lack_side_table")  # IKEA ASM ids: 0 NA, 7 flip table, 21 pick up leg, 31 spin leg
    assert [task.action_index(i) for i in (21, np.int64(31), 7, 99)] == [2, 3, 1, 0]
    assert type(task.action_index(np.int64(31))) is int
    ids = np.repeat([0, 21, 31, 21, 31, 21, 31, 21, 31, 7, 0], 30)
    training = make_trial(task, "training", np.repeat(task.step_actions, 20), task.fps)
    tracker = make_tracker("baseline", fit_durations(task, [training]))
    tracker.reset()
    steps = [tracker.update(task.action_index(class_id)) for class_id in ids]
    # No two neighbouring steps share an action, so each step begins on the third frame of its action.
    np.testing.assert_array_equal(steps, np.maximum(np.arange(len(ids)) - 2, 0) // 30)
    # Unmapped, the ids are not action indices of the task: the tracker refuses them.
    tracker.reset()
    with pytest.raises(DataError, match="map dataset class ids with Task.action_index"):
        tracker.update(int(ids[30]))


def test_negative_class_ids_are_an_error():
    task = load_task("lack_side_table")
    with pytest.raises(DataError, match="class id -1 is negative"):
        task.action_index(-1)
    with pytest.raises(DataError, match="class id -3 is negative"):
        task.action_index(np.array([0, -3, 21]))
    for not_ids in (np.array([7.9, 21.2]), 7.9, ["7"], True):
        with pytest.raises(DataError, match="class ids must be integers"):
            task.action_index(not_ids)
    assert task.action_index(np.array([10**12, 31])).tolist() == [0, 3]  # no table as long as the largest id
    assert task.action_index([]).tolist() == []


def test_user_task_from_yaml(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("name: bolt_plate\nfps: 15\nactions: {0: idle, 4: pick bolt, 9: drive bolt}\nsteps: [0, 4, 9, 4, 9, 0]\n")
    task = load_task(path)
    assert task.n_steps == 6 and task.step_actions.tolist() == [0, 1, 2, 1, 2, 0] and task.fps == 15


@pytest.mark.parametrize(
    "content, field",
    [
        ({"name": "x", "actions": {"1": "a"}, "steps": [0, 1, 0]}, "actions"),
        ({"name": "x", "actions": {"0": "n", "1": "a"}, "steps": [0, 2, 0]}, "steps: action ids [2] are not in 'actions'"),
        ({"name": "x", "actions": {"0": "n", "1": "a"}, "steps": [1, 1, 0]}, "steps: must begin and end"),
        ({"name": "X Y", "actions": {"0": "n", "1": "a"}, "steps": [0, 1, 0]}, "name"),
        ({"name": "x", "actions": {"0": "n", "1": "a"}}, "steps"),
    ],
)
def test_invalid_task_files_name_the_file_and_the_field(tmp_path, content, field):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"fps": 30} | content))
    with pytest.raises(DataError) as error:
        load_task(path)
    assert "bad.json" in str(error.value) and field in str(error.value)


def test_malformed_yaml_and_unknown_task(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: [unclosed\n")
    with pytest.raises(DataError, match="broken.yaml: not valid YAML"):
        load_task(path)
    with pytest.raises(DataError, match="unknown task 'kallax'"):
        load_task("kallax")


def test_a_task_file_with_a_negative_action_id_or_not_utf8_is_one_line(tmp_path):
    path = tmp_path / "neg.yaml"
    path.write_text("name: neg\nfps: 30\nactions: {0: NA, -1: a, 3: b}\nsteps: [0, -1, 3, 0]\n")
    with pytest.raises(DataError, match=r"neg.yaml: invalid task: actions: action ids are class ids, 0 or more; got -1"):
        load_task(path)
    path.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(DataError, match=r"neg.yaml: not UTF-8 text \(byte 9\)"):
        load_task(path)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("actions: {0: NA, 1: a}\nsteps: [0, true, 0]\n", "steps.1: Input should be a valid integer"),
        ("actions: {0: NA, 1: a}\nsteps: [0, 1, 0]\nfps: .inf\n", "fps: Input should be a finite number"),
        ("actions: {0: NA, 1: ''}\nsteps: [0, 1, 0]\n", "actions.1: String should have at least 1 character"),
        ("actions: {0: NA, 4: a}\nsteps: [4, 0]\n", r"steps: must begin and end with the null action 0 \(got \[4, 0\]\)"),
        ("actions: {0: NA, 4: a}\nsteps: [0, 0]\n", r"steps: needs at least one step between the null steps at both ends \(got \[0, 0\]\)"),
        ("actions: {0: NA, 4: a}\nsteps: [0, 4, 0, 4, 0]\n", "steps: only the first and last step may be null"),
    ],
)
def test_a_task_value_that_would_be_misread_is_an_error(tmp_path, text, message):
    path = tmp_path / "task.yaml"
    path.write_text("name: mine\n" + text + ("" if "fps" in text else "fps: 30\n"))
    with pytest.raises(DataError, match=rf"task.yaml: invalid task: {message}$"):
        load_task(path)


@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_a_task_file_without_fps_is_an_error_naming_the_file_and_the_field(tmp_path, suffix):
    path = (tmp_path / "nofps").with_suffix(suffix)
    path.write_text(json.dumps({"name": "x", "actions": {"0": "idle", "1": "a"}, "steps": [0, 1, 0]}))
    with pytest.raises(DataError) as caught:
        load_task(path)
    assert str(caught.value) == f"{path}: invalid task: fps: required, the frame rate of the task's videos (e.g. fps: 30)"


def test_every_builtin_task_file_gives_its_fps():
    for name in builtin_task_names():
        assert "fps" in yaml.safe_load((resources.files("stagetrack") / "builtin" / f"{name}.yaml").read_text()), name


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("steps: [0, 1, 0\nactions: {0: NA, 1: a}\n", "line 3, column 8: expected ',' or ']', but got ':'"),
        ("actions: {0: NA, 1: a, 1: b}\nsteps: [0, 1, 0]\n", "line 2, column 24: key 1 appears twice"),  # not the last value
    ],
)
def test_a_yaml_error_is_one_line_with_its_line_and_column(tmp_path, text, problem):
    path = tmp_path / "task.yaml"
    path.write_text("name: mine\n" + text)
    with pytest.raises(DataError) as caught:
        load_task(path)
    assert str(caught.value) == f"{path}: not valid YAML: {problem}"
