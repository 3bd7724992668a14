"""Recognizer output files (results JSON, .probs.npz) and their discovery through the data folder."""

import json

import numpy as np
import pytest

from stagetrack.datasets import open_data
from stagetrack.datasets.ikea_asm import builtin_classes
from stagetrack.datasets.recognizers import read_probabilities, read_results, write_outputs
from stagetrack.errors import DataError
from stagetrack.task import load_task
from stagetrack.trial import make_trial

pytestmark = pytest.mark.realdata


def test_results_map_runs_to_action_indices(trials, ikea):
    predictions = read_results(ikea / "predictions" / "stgcn.json", trials, builtin_classes())
    assert set(predictions) == {t.name for t in trials}
    for trial in trials:
        assert predictions[trial.name].shape == (trial.n_frames,)
        assert predictions[trial.name].min() >= 0 and predictions[trial.name].max() < trial.task.n_actions
    # First runs of the first scan in stgcn.json: NA [0, 64), align leg screw [64, 128), spin leg [128, 384).
    first = next(t for t in trials if t.name == "Lack_TV_Bench/0008_black_floor_08_04_2019_08_28_11_26")
    spin_leg = first.task.action_names.index("spin leg")
    assert set(predictions[first.name][:128].tolist()) == {0}
    assert set(predictions[first.name][128:384].tolist()) == {spin_leg}


def test_results_with_wrong_frame_count_name_the_file(trials, ikea, tmp_path):
    trial = trials[0]
    results = json.loads((ikea / "predictions" / "stgcn.json").read_text())
    results["results"][trial.name][-1]["segment"][1] -= 10
    path = tmp_path / "short.json"
    path.write_text(json.dumps(results))
    with pytest.raises(DataError, match=rf"{path}: {trial.n_frames - 10} frames of predictions"):
        read_results(path, [trial], builtin_classes())


def test_results_missing_trial_is_named(trials, tmp_path):
    path = tmp_path / "empty.json"
    path.write_text('{"version": "VERSION 1.3", "results": {}}')
    with pytest.raises(DataError, match=rf"{path}: no results for trial '{trials[0].name}'"):
        read_results(path, trials[:1], builtin_classes())


def test_probabilities_leave_out_or_sum_into_null_the_classes_outside_the_task(trials, ikea):
    path = ikea / "predictions" / "stgcn.probs.npz"
    dropped, summed = (read_probabilities(path, trials, 33, outside) for outside in ("drop", "null"))
    raw_archive = np.load(path)
    for trial in trials:
        for probabilities in (dropped, summed):
            probs = probabilities[trial.name]
            assert probs.shape == (trial.n_frames, trial.task.n_actions) and probs.dtype == np.float64
            np.testing.assert_allclose(probs.sum(axis=1), 1.0, atol=1e-12)
    trial = trials[0]
    raw = raw_archive[trial.name.replace("/", "__")].astype(np.float64)
    task_columns = list(trial.task.action_ids[1:])
    outside = [c for c in range(33) if c not in task_columns and c != 0]
    # Left out: the vector conditioned on the task's classes (null is class 0, "NA", alone).
    kept = raw[:, [0, *task_columns]]
    np.testing.assert_allclose(dropped[trial.name], kept / kept.sum(axis=1, keepdims=True))
    # Summed into null: every class that maps to null adds up in column 0.
    raw /= raw.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(summed[trial.name][:, 1:], raw[:, task_columns])
    np.testing.assert_allclose(summed[trial.name][:, 0], raw[:, [0, *outside]].sum(axis=1))


def test_a_frame_with_all_its_probability_outside_the_task_is_no_evidence(trials, tmp_path):
    trial = trials[0]
    probs = np.full((trial.n_frames, 33), 1e-3)
    outside = next(c for c in range(33) if c not in trial.task.action_ids)
    probs[:5] = 0.0
    probs[:5, outside] = 1.0
    path = tmp_path / "outside.probs.npz"
    np.savez(path, **{trial.name.replace("/", "__"): probs})
    read = read_probabilities(path, [trial], 33)[trial.name]
    np.testing.assert_allclose(read[:5], 1.0 / trial.task.n_actions)
    assert read_probabilities(path, [trial], 33, "null")[trial.name][:5, 0].tolist() == [1.0] * 5


def test_probabilities_missing_trial_and_wrong_shape(trials, tmp_path):
    trial = trials[0]
    path = tmp_path / "bad.probs.npz"
    np.savez(path, other=np.ones((trial.n_frames, 33)))
    with pytest.raises(DataError, match=rf"{path}: no probabilities for trial '{trial.name}'"):
        read_probabilities(path, [trial], 33)
    np.savez(path, **{trial.name.replace("/", "__"): np.ones((trial.n_frames, 30))})
    with pytest.raises(DataError, match=r"has shape \(\d+, 30\), expected \(frames, 33\)"):
        read_probabilities(path, [trial], 33)
    for not_numbers in (np.full((trial.n_frames, 33), "x"), np.array([{"p": 1}] * trial.n_frames, dtype=object)):
        np.savez(path, **{trial.name.replace("/", "__"): not_numbers})
        with pytest.raises(DataError, match=rf"{path}: array '.+' is not numbers"):
            read_probabilities(path, [trial], 33)


def test_folder_lists_recognizers(shared_data):
    folder = open_data(shared_data)
    hard = ["c3d", "hcn", "i3d_depth", "i3d_rgb_dev1", "i3d_rgb_dev2", "i3d_rgb_dev3", "p3d", "stgcn"]
    assert folder.recognizer_names() == hard
    assert open_data(shared_data / "ikea_asm").recognizer_names(soft=True) == ["hcn", "i3d_rgb_dev3", "stgcn"]


def test_folder_reads_hard_and_soft_outputs(shared_data, trials):
    folder = open_data(shared_data)
    hard = folder.recognizer("hcn", trials)
    soft = folder.recognizer("hcn", trials, soft=True)
    trial = trials[0]
    assert hard.covers(trial) and soft.soft and soft.label == "hcn (soft)"
    assert hard.observations(trial).shape == (trial.n_frames,)
    assert soft.observations(trial).shape == (trial.n_frames, trial.task.n_actions)
    summed = folder.recognizer("hcn", trials, soft=True, outside="null")
    assert summed.label == "hcn (soft, outside classes as null)"
    # Read another way, the outputs are another input: networks trained on one are not reused for the other.
    assert len({hard.key, soft.key, summed.key}) == 3
    assert not np.allclose(summed.observations(trial), soft.observations(trial))


def test_unknown_recognizer_lists_available(shared_data, trials):
    expected = r"no class probabilities of recognizer 'c3d' \(available: hcn, i3d_rgb_dev3, stgcn"
    with pytest.raises(DataError, match=expected):
        open_data(shared_data).recognizer("c3d", trials, soft=True)


def test_written_outputs_are_read_back_by_path_for_ha4m(shared_data, tmp_path):
    """A recognizer of our own, written outside the data folder, serves HA4M trials by path."""
    folder = open_data(shared_data)
    ha4m = [t for t in folder.trials(["ha4m_gear_train"])]
    classes = load_task("ha4m_gear_train").actions
    rng = np.random.default_rng(0)
    probs = {}
    for t in ha4m:
        p = rng.dirichlet(np.ones(13), t.n_frames)
        p[np.arange(t.n_frames), np.array(t.task.action_ids)[t.actions]] += 2.0
        probs[t.name] = p / p.sum(axis=1, keepdims=True)
    write_outputs(tmp_path / "predictions", "ours", probs, classes, details="test")
    hard = folder.recognizer(str(tmp_path / "predictions" / "ours"), ha4m + folder.trials(["lack_side_table"]))
    assert hard.name == "ours" and {n for n in hard.outputs} == {t.name for t in ha4m}
    for t in ha4m:
        np.testing.assert_array_equal(hard.observations(t), t.actions)
    soft = folder.recognizer(str(tmp_path / "predictions" / "ours.probs.npz"), ha4m, soft=True)
    np.testing.assert_allclose(soft.observations(ha4m[0]), probs[ha4m[0].name], atol=2e-3)


def test_missing_folder_and_written_file_are_clear(tmp_path, shared_data):
    with pytest.raises(DataError, match=rf"{tmp_path / 'nope'}: folder does not exist"):
        open_data(tmp_path / "nope")
    trial = make_trial(load_task("ha4m_gear_train"), "x", np.zeros(5, np.int64), 30)
    with pytest.raises(DataError, match=r"or give the path of a .json file"):
        open_data(shared_data).recognizer(str(tmp_path / "absent"), [trial])
