import json
from pathlib import Path

import numpy as np
import pytest

from stagetrack.datasets.ikea_asm import (
    builtin_classes,
    folder_classes,
    read_classes,
    read_ground_truth,
    untracked_furniture,
)
from stagetrack.errors import DataError
from stagetrack.task import builtin_tasks, load_task

@pytest.fixture(scope="module")
def database(ikea) -> dict:
    return json.loads((ikea / "gt_segments.json").read_text())["database"]


def write_gt(folder: Path, annotation: object, key: str = "Lack_Side_Table/scan") -> Path:
    path = folder / "gt_segments.json"
    video = {"subset": "testing", "annotation": annotation}
    path.write_text(json.dumps({"version": "VERSION 1.3", "database": {key: video}}))
    return path


SIDE_TABLE_SCRIPT = [["NA", 0, 5], ["pick up leg", 5, 8], ["spin leg", 8, 12], ["pick up leg", 12, 14],
                     ["spin leg", 14, 17], ["pick up leg", 17, 19], ["spin leg", 19, 22], ["pick up leg", 22, 24],
                     ["spin leg", 24, 27], ["other", 27, 30], ["flip table", 30, 33], ["NA", 33, 36]]


def segments(rows) -> list[dict]:
    return [{"label": label, "segment": [start, end]} for label, start, end in rows]


@pytest.mark.realdata
def test_classes_file_matches_builtin_classes(ikea):
    classes = read_classes(ikea / "classes.txt")
    assert classes == builtin_classes()
    assert len(classes) == 33 and classes[0] == "NA" and classes[31] == "spin leg"


def test_folder_without_classes_falls_back_to_builtin(tmp_path):
    assert folder_classes(tmp_path) == builtin_classes()


def test_bad_class_line_names_file_and_line(tmp_path):
    path = tmp_path / "classes.txt"
    path.write_text("0\tNA\nseven flip table\n")
    with pytest.raises(DataError, match=r"classes.txt: line 2"):
        read_classes(path)


@pytest.mark.realdata
def test_videos_per_furniture(trials, ikea):
    counts = {task.name: sum(t.task.name == task.name for t in trials) for task in builtin_tasks("ikea_asm")}
    assert counts == {"lack_coffee_table": 14, "lack_side_table": 15, "lack_tv_bench": 15}
    assert untracked_furniture(ikea / "gt_segments.json", builtin_tasks("ikea_asm")) == {"Kallax_Shelf_Drawer": 29}


@pytest.mark.realdata
def test_trials_match_segments(trials, database, ikea):
    for trial in trials:
        annotation = database[trial.name]["annotation"]
        assert trial.n_frames == annotation[-1]["segment"][1]
        assert np.all(np.diff(trial.steps) >= 0), trial.name
        assert trial.subset == "testing" and trial.fps == 25
        assert trial.source == str(ikea / "gt_segments.json")


@pytest.mark.realdata
def test_segment_labels_become_task_action_indices(trials, database):
    trial = trials[0]
    for entry in database[trial.name]["annotation"]:
        start, end = entry["segment"]
        names = {trial.task.action_names[a] for a in trial.actions[start:end]}
        expected = entry["label"] if entry["label"] in trial.task.action_names else "NA"
        assert names == {expected}


def test_small_script_trial_follows_every_step(tmp_path):
    task = load_task("lack_side_table")
    [trial] = read_ground_truth(write_gt(tmp_path, segments(SIDE_TABLE_SCRIPT)), builtin_classes(), [task])
    assert trial.n_frames == 36
    assert trial.actions[27:30].tolist() == [0, 0, 0]  # 'other' is not in the task: null
    assert trial.steps[[0, 5, 8, 30, 33]].tolist() == [0, 1, 2, 9, 10]


@pytest.mark.parametrize(
    ("annotation", "message"),
    [
        ([], r"'annotation' must be a non-empty list"),
        ([{"label": "NA"}], r"annotation\[0\] must be an object with 'label' and 'segment'"),
        (segments([["NA", 0, 5], ["jump", 5, 8]]), r"annotation\[1\]\.label 'jump' is not one of the 33"),
        (segments([["NA", 0, 5], ["spin leg", 4, 8]]), r"annotation\[1\]\.segment starts at frame 4 and overlaps"),
        (segments([["NA", 0, 5], ["spin leg", 6, 8]]), r"annotation\[1\]\.segment starts at frame 6 and leaves a gap"),
        (segments([["NA", -2, 5]]), r"annotation\[0\]\.segment is \[-2, 5\], expected 0 <= start < end"),
        (segments([["NA", 1, 5]]), r"annotation\[0\]\.segment starts at frame 1"),
        ([{"label": "NA", "segment": [0, 2.5]}], r"expected \[start, end\] in whole frames"),
    ],
)
def test_bad_annotation_names_file_video_and_field(tmp_path, annotation, message):
    path = write_gt(tmp_path, annotation)
    with pytest.raises(DataError, match=message) as error:
        read_ground_truth(path, builtin_classes(), [load_task("lack_side_table")])
    assert str(path) in str(error.value) and "'Lack_Side_Table/scan'" in str(error.value)


def test_malformed_json_names_the_file(tmp_path):
    path = tmp_path / "gt_segments.json"
    path.write_text('{"database": {"Lack_Side_Table/x": ')
    with pytest.raises(DataError, match=rf"{path}: not valid JSON"):
        read_ground_truth(path, builtin_classes(), builtin_tasks("ikea_asm"))


def test_missing_database_is_named(tmp_path):
    path = tmp_path / "gt_segments.json"
    path.write_text('{"version": "VERSION 1.3"}')
    with pytest.raises(DataError, match=r"'database' object"):
        read_ground_truth(path, builtin_classes(), builtin_tasks("ikea_asm"))


def test_key_without_furniture_folder_is_an_error(tmp_path):
    path = write_gt(tmp_path, segments(SIDE_TABLE_SCRIPT), key="scan_only")
    with pytest.raises(DataError, match=r"'scan_only' is not of the form '<Furniture>/<scan>'"):
        read_ground_truth(path, builtin_classes(), builtin_tasks("ikea_asm"))
