"""Skeleton readers for the recognizer: OpenPose keypoint JSON, Azure Kinect confidences, HA4M arrays by layout."""

import json
from pathlib import Path

import numpy as np
import pytest

from stagetrack.datasets.ha4m import RAW_COLUMNS, read_raw_body
from stagetrack.datasets.openpose import read_openpose_folder
from stagetrack.errors import DataError
from stagetrack.recognition.data import read_trial_skeleton, skeleton_trials
from stagetrack.skeletons import get_layout
from stagetrack.task import load_task
from stagetrack.trial import make_trial


def write_keypoints(folder: Path, frame: int, people: list[np.ndarray]) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    document = {"version": 1.3, "people": [{"person_id": [-1], "pose_keypoints_2d": p.ravel().tolist()} for p in people]}
    (folder / f"scan_video_{frame:012d}_keypoints.json").write_text(json.dumps(document))


def person(n_joints: int, x: float, confidence: float) -> np.ndarray:
    keypoints = np.column_stack([np.full(n_joints, x), np.arange(n_joints, dtype=float), np.full(n_joints, confidence)])
    keypoints[3] = 0.0  # a keypoint OpenPose did not find
    return keypoints


@pytest.mark.parametrize("name, n_joints", [("openpose-coco18", 18), ("openpose-body25", 25)])
def test_openpose_frames_in_order_most_confident_person(tmp_path, name, n_joints):
    layout = get_layout(name)
    for frame in (10, 2, 0):  # written out of order; the number in the name orders them
        write_keypoints(tmp_path, frame, [person(n_joints, frame, 0.3), person(n_joints, 100 + frame, 0.8)])
    write_keypoints(tmp_path, 11, [])
    skeleton = read_openpose_folder(tmp_path, layout)
    assert skeleton.positions.shape == (4, n_joints, 2) and skeleton.confidence.shape == (4, n_joints)
    assert skeleton.positions[:3, 0, 0].tolist() == [100, 102, 110]
    assert skeleton.confidence[0, 3] == 0 and skeleton.confidence[0, 4] == 0.8
    assert not skeleton.confidence[3].any()


def test_openpose_wrong_keypoint_count_and_nan_are_clear_errors(tmp_path):
    write_keypoints(tmp_path, 0, [person(25, 1, 0.9)])
    with pytest.raises(DataError, match=r"people\.0\.pose_keypoints_2d holds 25 keypoints, expected 18 x \(x, y, c\) for layout 'openpose-coco18'"):
        read_openpose_folder(tmp_path, get_layout("openpose-coco18"))
    bad = person(25, 1, 0.9)
    bad[6, 1] = np.nan
    write_keypoints(tmp_path, 0, [bad])
    with pytest.raises(DataError, match=r"frame 0, joint 6 \(LElbow\): coordinates \[1\.0, nan\]"):
        read_openpose_folder(tmp_path, get_layout("openpose-body25"))
    with pytest.raises(DataError, match=r"missing: no such folder of OpenPose keypoint files"):
        read_openpose_folder(tmp_path / "missing", get_layout("openpose-body25"))


def test_raw_azure_kinect_confidence_levels(tmp_path):
    header = RAW_COLUMNS.replace(" ", "\t")
    rows = [header] + [
        "\t".join(map(str, [0, j, j % 4, j, 2 * j, 3 * j, 1, 0, 0, 0, 0, 0, 0, 0])) for j in range(32)
    ]
    (tmp_path / "frame_0.txt").write_text("\n".join(rows) + "\n")
    (tmp_path / "frame_1.txt").write_text(header + "\n")
    positions, confidence = read_raw_body(tmp_path)
    assert positions.shape == (2, 32, 3) and confidence[0, :5].tolist() == [0, 1, 2, 3, 0]
    assert np.isnan(positions[1]).all() and not confidence[1].any()


def test_trial_skeletons_by_layout_on_the_real_feature_release(shared_data):
    from stagetrack.datasets import open_data

    trials = open_data(shared_data).trials(["ha4m_gear_train"])
    arms = skeleton_trials(trials[:1], get_layout("ha4m-armskel"))[0]
    upper = read_trial_skeleton(trials[0], get_layout("ha4m-upskel"))
    assert arms.skeleton.positions.shape == (trials[0].n_frames, 14, 3)
    np.testing.assert_array_equal(arms.skeleton.positions, upper.positions[:, 3:17])
    assert arms.labels.max() <= 12 and arms.fps == 30
    with pytest.raises(DataError, match=r"Skeletons: no such folder of Azure Kinect skeleton files"):
        read_trial_skeleton(trials[0], get_layout("azure-kinect"))


def test_skeleton_file_with_wrong_joint_count_or_frames_is_a_clear_error(tmp_path):
    task = load_task("ha4m_gear_train")
    (tmp_path / "GroundTruth").mkdir()
    (tmp_path / "UpSkel").mkdir()
    truth = tmp_path / "GroundTruth" / "IDU001V009.txt"
    truth.write_text("\n".join(["0"] * 10) + "\n")
    trial = make_trial(task, "IDU001V009", np.zeros(10, np.int64), 30, source=str(truth))
    np.save(tmp_path / "UpSkel" / "IDU001V009.npy", np.ones((42, 10)))
    with pytest.raises(DataError, match=r"UpSkel/IDU001V009\.npy: UpSkel array has shape \(42, 10\), expected \(69, frames\)"):
        skeleton_trials([trial], get_layout("ha4m-upskel"))
    np.save(tmp_path / "UpSkel" / "IDU001V009.npy", np.ones((69, 8)))
    with pytest.raises(DataError, match=r"8 skeleton frames, but the ground truth of 'IDU001V009'"):
        skeleton_trials([trial], get_layout("ha4m-upskel"))
    with pytest.raises(DataError, match=r"needs the folder of the OpenPose files"):
        skeleton_trials([trial], get_layout("openpose-body25"))


def test_ikea_asm_pose_files_are_found_below_the_pose_root(tmp_path):
    task = load_task("lack_side_table")
    trial = make_trial(task, "Lack_Side_Table/0001_scan", np.zeros(3, np.int64), 25)
    folder = tmp_path / "Lack_Side_Table" / "0001_scan" / "dev3" / "predictions" / "pose2d" / "openpose"
    for frame in range(3):
        write_keypoints(folder, frame, [person(25, frame, 0.9)])
    (loaded,) = skeleton_trials([trial], get_layout("openpose-body25"), pose_root=tmp_path)
    assert loaded.skeleton.positions[:, 0, 0].tolist() == [0, 1, 2] and loaded.fps == 25
    assert loaded.labels.tolist() == [0, 0, 0]


def test_raw_azure_kinect_masks_missing_bodies_and_rejects_nan_joints(tmp_path):
    header = RAW_COLUMNS.replace(" ", "\t")
    folder = tmp_path / "IDU001V009" / "Skeletons"
    folder.mkdir(parents=True)

    def write_frame(index: int, bad_joint: int | None = None) -> None:
        rows = [header] + [
            "\t".join(map(str, [0, j, 2, "nan" if j == bad_joint else j, 2 * j, 3 * j, 1, 0, 0, 0, 0, 0, 0, 0]))
            for j in range(32)
        ]
        (folder / f"frame_{index}.txt").write_text("\n".join(rows) + "\n")

    write_frame(0)
    (folder / "frame_1.txt").write_text(header + "\n")  # no body in this frame
    truth = tmp_path / "IDU001V009" / "Labels.txt"
    trial = make_trial(load_task("ha4m_gear_train"), "IDU001V009", np.zeros(2, np.int64), 30, source=str(truth))
    skeleton = read_trial_skeleton(trial, get_layout("azure-kinect"))
    assert not skeleton.positions[1].any() and not skeleton.confidence[1].any()
    write_frame(0, bad_joint=5)
    with pytest.raises(DataError, match=r"Skeletons: frame 0, joint 5 .*nan"):
        read_trial_skeleton(trial, get_layout("azure-kinect"))
