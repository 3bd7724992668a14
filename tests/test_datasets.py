from collections import Counter

import pytest

from stagetrack.datasets import load_dataset, open_data
from stagetrack.datasets.ikea_asm import find_ikea_folder
from stagetrack.errors import DataError

ALL_TASKS = {"ha4m_gear_train": 3, "lack_coffee_table": 14, "lack_side_table": 15, "lack_tv_bench": 15}


@pytest.mark.realdata
@pytest.mark.parametrize(
    ("folder", "expected"),
    [
        ("", ALL_TASKS),
        ("ikea_asm", {k: v for k, v in ALL_TASKS.items() if k.startswith("lack")}),
        ("ha4m", {"ha4m_gear_train": 3}),
        ("ha4m/Demo", {"ha4m_gear_train": 3}),
    ],
)
def test_layouts_are_detected(shared_data, folder, expected):
    trials = load_dataset(shared_data / folder)
    assert Counter(t.task.name for t in trials) == expected


@pytest.mark.realdata
def test_tasks_filter_and_split(shared_data):
    trials = load_dataset(shared_data, tasks=["lack_side_table", "ha4m_gear_train"], ha4m_split="split3")
    assert Counter(t.task.name for t in trials) == {"lack_side_table": 15, "ha4m_gear_train": 3}
    assert {t.subset for t in trials if t.task.dataset == "ha4m"} == {"testing"}
    assert all(t.skeleton is None for t in trials)
    assert all(t.skeleton is not None for t in load_dataset(shared_data / "ha4m", with_skeleton=True))


@pytest.mark.realdata
def test_unknown_or_absent_task(shared_data):
    with pytest.raises(DataError, match=r"unknown task\(s\) kallax: expected built-in tasks .*lack_side_table"):
        load_dataset(shared_data, tasks=["kallax"])
    with pytest.raises(DataError, match=r"ikea_asm: no trials of task\(s\) ha4m_gear_train"):
        load_dataset(shared_data / "ikea_asm", tasks=["ha4m_gear_train"])
    with pytest.raises(DataError, match=r"expected a list of task names, e.g. \['lack_side_table'\]"):
        open_data(shared_data).trials("lack_side_table")


@pytest.mark.realdata
def test_find_ikea_folder_and_untracked_videos(shared_data, tmp_path):
    assert find_ikea_folder(shared_data) == shared_data / "ikea_asm"
    assert find_ikea_folder(shared_data / "ikea_asm") == shared_data / "ikea_asm"
    assert find_ikea_folder(tmp_path) is None
    assert open_data(shared_data).untracked_videos() == {"Kallax_Shelf_Drawer": 29}
    assert open_data(shared_data / "ha4m").untracked_videos() == {}
    assert open_data(shared_data).datasets == ("ikea_asm", "ha4m")


def test_folder_without_a_dataset(tmp_path):
    (tmp_path / "notes.txt").write_text("nothing here")
    with pytest.raises(DataError, match=r"no dataset found; looked for an IKEA ASM folder \(gt_segments.json"):
        load_dataset(tmp_path)
