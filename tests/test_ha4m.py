from pathlib import Path

import numpy as np
import pytest

from stagetrack.datasets.ha4m import (
    RAW_COLUMNS,
    read_arm_skeleton,
    read_bundle,
    read_ground_truth_file,
    read_ha4m,
    read_labels_txt,
    read_raw_skeletons,
    read_upper_skeleton,
)
from stagetrack.errors import DataError
from stagetrack.steps import align
from stagetrack.task import load_task

TASK = load_task("ha4m_gear_train")


@pytest.fixture(scope="module")
def ha4m(shared_data) -> Path:
    return shared_data / "ha4m"


def script_labels(frames_per_run: int = 3) -> np.ndarray:
    """HA4M-style labels: consecutive repetitions merge into one run, as in the real files.

    Three frames a run, so that the run of action 2 can hold its three steps.
    """
    runs = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 0]
    return np.repeat(runs, frames_per_run)


def write_raw_frame(path: Path, bodies: list[int], offset: float = 0.0, header: bool = True) -> None:
    rows = [RAW_COLUMNS.replace(" ", "\t")] if header else []
    for body in bodies:
        for joint in reversed(range(32)):  # any row order: JointID places the joint
            xyz = [offset + body * 1000 + joint, joint + 0.5, -joint]
            rows.append("\t".join(map(str, [body, joint, 2, *xyz, 1, 0, 0, 0, 10, 20, 30, 40])))
    path.write_text("\n".join(rows) + "\n")


def write_raw_trial(folder: Path, labels: np.ndarray, first_frame: int = 0) -> Path:
    folder.mkdir(parents=True)
    rows = [f"{first_frame + i} {label} 0" for i, label in enumerate(labels)]
    (folder / "Labels.txt").write_text("\n".join(rows) + "\n")
    return folder / "Labels.txt"


@pytest.mark.realdata
def test_feature_release_trials(ha4m):
    trials = read_ha4m(ha4m, TASK)
    assert [(t.name, t.n_frames) for t in trials] == [("IDU001V001", 2427), ("IDU001V002", 2655), ("IDU001V003", 2669)]
    for trial in trials:
        assert align(TASK, trial.actions).follows_script
        assert np.all(np.diff(trial.steps) >= 0)
        assert trial.steps[0] == 0 and trial.steps[-1] == TASK.n_steps - 1
        assert trial.fps == 30 and trial.subset == "training"
        assert trial.skeleton.shape == (trial.n_frames, 23, 3)


@pytest.mark.realdata
def test_subsets_follow_the_chosen_split(ha4m):
    assert {t.subset for t in read_ha4m(ha4m, TASK, split="split3", with_skeleton=False)} == {"testing"}
    assert {t.subset for t in read_ha4m(ha4m, TASK, split="split1_newData", with_skeleton=False)} == {None}
    assert all(t.skeleton is None for t in read_ha4m(ha4m, TASK, with_skeleton=False))


@pytest.mark.realdata
def test_unknown_split_lists_available(ha4m):
    with pytest.raises(DataError, match=r"no train.split9.bundle or test.split9.bundle; splits available: split1, "):
        read_ha4m(ha4m, TASK, split="split9")


@pytest.mark.realdata
def test_bundles(ha4m):
    train, test = read_bundle(ha4m / "train.split1.bundle"), read_bundle(ha4m / "test.split1.bundle")
    assert len(train) == 152 and len(test) == 53 and not set(train) & set(test)
    assert train[0] == "IDU001V001"


@pytest.mark.realdata
def test_skeleton_layouts(ha4m):
    raw = np.load(ha4m / "Demo" / "UpSkel" / "IDU001V001.npy")
    upper = read_upper_skeleton(ha4m / "Demo" / "UpSkel" / "IDU001V001.npy")
    arms = read_arm_skeleton(ha4m / "Demo" / "ArmSkel" / "IDU001V001.npy")
    assert upper.shape == (2427, 23, 3) and arms.shape == (2427, 14, 3)
    assert upper[100, 5].tolist() == [raw[5, 100], raw[23 + 5, 100], raw[46 + 5, 100]]
    np.testing.assert_array_equal(arms, upper[:, 3:17])  # ArmSkel holds joints 4-17 of UpSkel


def test_skeleton_of_wrong_shape(tmp_path):
    path = tmp_path / "bad.npy"
    np.save(path, np.zeros((68, 10)))
    with pytest.raises(DataError, match=r"bad.npy: UpSkel array has shape \(68, 10\), expected \(69, frames\)"):
        read_upper_skeleton(path)


def test_ground_truth_file_and_bad_lines(tmp_path):
    path = tmp_path / "IDU002V001.txt"
    path.write_text("\n".join(map(str, script_labels())) + "\n")
    trial = read_ground_truth_file(path, TASK, subset="testing")
    assert trial.name == "IDU002V001" and trial.subset == "testing" and trial.n_frames == 42
    assert trial.steps[3:9].tolist() == [1, 1, 1, 2, 3, 4]  # the one run of action 2 covers steps 2-4
    path.write_text("0\n1\n1 2\n")
    with pytest.raises(DataError, match=r"IDU002V001.txt: line 3: got '1 2'; expected one HA4M label id per line"):
        read_ground_truth_file(path, TASK)
    path.write_text("0\n\n1\n")
    with pytest.raises(DataError, match=r"line 2: got ''"):
        read_ground_truth_file(path, TASK)
    path.write_text("0\n99999999999999999999999\n")
    with pytest.raises(DataError, match=r"line 2: got '99999999999999999999999'; expected one HA4M label id per line"):
        read_ground_truth_file(path, TASK)
    path.write_text("0\n13\n")
    with pytest.raises(DataError, match=r"line 2: label id 13, expected an HA4M label id 0..12"):
        read_ground_truth_file(path, TASK)


@pytest.mark.parametrize("first_frame", [0, 1])
def test_labels_txt_uses_the_step_column(tmp_path, first_frame):
    labels = script_labels()
    path = write_raw_trial(tmp_path / "IDU003V002", labels, first_frame)
    trial = read_labels_txt(path, TASK)
    assert trial.name == "IDU003V002"
    np.testing.assert_array_equal(trial.actions, labels)
    assert align(TASK, trial.actions).follows_script


def test_labels_txt_rejects_missing_frames(tmp_path):
    path = tmp_path / "Labels.txt"
    path.write_text("1 0 0\n2 1 0\n4 1 0\n")
    with pytest.raises(DataError, match=r"Labels.txt: line 3: frame 4 follows frame 2, expected consecutive frames"):
        read_labels_txt(path, TASK)
    path.write_text("5 0 0\n6 1 0\n")
    with pytest.raises(DataError, match=r"line 1: first frame is 5, expected 0 or 1"):
        read_labels_txt(path, TASK)
    path.write_text("1 0 0\n2 1\n")
    with pytest.raises(DataError, match=r"line 2: got '2 1'; expected 'frame step sub_label'"):
        read_labels_txt(path, TASK)


def test_raw_skeletons_take_the_first_body_in_frame_order(tmp_path):
    folder = tmp_path / "Skeletons"
    folder.mkdir()
    write_raw_frame(folder / "frame_10.txt", [1], offset=10)
    write_raw_frame(folder / "frame_2.txt", [3, 1], offset=2, header=False)
    (folder / "frame_11.txt").write_text(RAW_COLUMNS.replace(" ", "\t") + "\n")  # nobody tracked
    skeleton = read_raw_skeletons(folder)
    assert skeleton.shape == (3, 32, 3)
    assert skeleton[0, 7].tolist() == [2 + 3000 + 7, 7.5, -7]  # frame 2 first, body 3 listed first
    assert skeleton[1, 31].tolist() == [10 + 1000 + 31, 31.5, -31]
    assert np.isnan(skeleton[2]).all()


def test_raw_skeleton_with_missing_joint(tmp_path):
    folder = tmp_path / "Skeletons"
    folder.mkdir()
    write_raw_frame(folder / "0.txt", [0])
    lines = (folder / "0.txt").read_text().splitlines()
    (folder / "0.txt").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(DataError, match=r"0.txt: body 0 has JointIDs .*, expected 0..31 once each"):
        read_raw_skeletons(folder)


def test_raw_release_folder_with_bundles(tmp_path):
    labels = script_labels()
    trial_folder = tmp_path / "HA4M" / "IDU005V001"
    write_raw_trial(trial_folder, labels, first_frame=1)
    (trial_folder / "Skeletons").mkdir()
    for frame in range(len(labels)):
        write_raw_frame(trial_folder / "Skeletons" / f"{frame}.txt", [0], offset=frame)
    write_raw_trial(tmp_path / "HA4M" / "IDU005V002", labels)
    (tmp_path / "train.split2.bundle").write_text("IDU005V001.txt\n")
    (tmp_path / "test.split2.bundle").write_text("IDU005V002.txt\n")
    first, second = read_ha4m(tmp_path, TASK, split="split2")
    assert (first.name, first.subset, second.name, second.subset) == ("IDU005V001", "training", "IDU005V002", "testing")
    assert first.skeleton.shape == (len(labels), 32, 3) and first.skeleton[3, 0, 0] == 3
    assert second.skeleton is None


def test_trial_in_both_bundles_is_an_error(tmp_path):
    write_raw_trial(tmp_path / "IDU005V001", script_labels())
    (tmp_path / "train.split1.bundle").write_text("IDU005V001.txt\n")
    (tmp_path / "test.split1.bundle").write_text("IDU005V001.txt\n")
    with pytest.raises(DataError, match=r"test.split1.bundle: trial 'IDU005V001' is also in the training bundle"):
        read_ha4m(tmp_path, TASK)


def test_folder_without_trials(tmp_path):
    with pytest.raises(DataError, match=r"no HA4M trials \(looked for \*\*/GroundTruth/\*.txt"):
        read_ha4m(tmp_path, TASK)
