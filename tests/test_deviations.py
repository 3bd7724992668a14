import itertools

import numpy as np
import pytest

from stagetrack.datasets import load_dataset
from stagetrack.datasets.deviations import ExtraRun, deviation_report, format_deviations
from stagetrack.task import load_task
from stagetrack.trial import make_trial

SIDE_TABLE = load_task("lack_side_table")
NULL, FLIP, PICK, SPIN = 0, 1, 2, 3  # action indices of lack_side_table


def side_table_trial(name: str, runs: list[int], frames_per_run: int = 10):
    """Runs of 10 frames, each after 5 null frames (so that equal runs stay apart), at 25 fps."""
    actions = np.concatenate([np.repeat([NULL, action], [5, frames_per_run]) for action in runs] + [[NULL] * 5])
    return make_trial(SIDE_TABLE, name, actions, fps=25)


SCRIPT = [PICK, SPIN, PICK, SPIN, PICK, SPIN, PICK, SPIN, FLIP]
# Flips first (extra), then spins one leg twice without picking the second one up (step 3 skipped).
DEVIANT = [FLIP, PICK, SPIN, SPIN, PICK, SPIN, PICK, SPIN, FLIP]


def test_skipped_steps_and_extra_runs_are_reported():
    [report] = deviation_report([side_table_trial("ok", SCRIPT), side_table_trial("odd", DEVIANT)])
    assert (report.task, report.n_trials, report.n_following) == ("lack_side_table", 2, 1)
    [deviant] = report.deviating
    assert deviant.trial == "odd"
    assert deviant.skipped == ("3: pick up leg",)
    assert deviant.extra == (ExtraRun("flip table", 5 / 25),)
    assert report.tally == {"skipped step 3: pick up leg": 1, "extra 'flip table'": 1}
    assert report.mean_length_s == pytest.approx((9 * 15 + 5) / 25)


def test_tally_counts_occurrences_commonest_first():
    twice_extra = [PICK, SPIN, FLIP] + SCRIPT[:-1] + [FLIP]
    [report] = deviation_report([side_table_trial("a", twice_extra), side_table_trial("b", DEVIANT)])
    assert report.n_following == 0
    assert list(report.tally.items())[0] == ("extra 'flip table'", 2)


def test_format_names_tasks_counts_and_untracked_videos():
    report = deviation_report([side_table_trial("ok", SCRIPT), side_table_trial("odd", DEVIANT)])
    text = format_deviations(report, {"Kallax_Shelf_Drawer": 29})
    assert "## Lack Side Table (`lack_side_table`)" in text
    assert "2 trials, mean length 5.6 s; 1 follow the script exactly, 1 deviate." in text
    assert "| extra 'flip table' | 1 |" in text
    assert "- `odd`: skipped step 3: pick up leg; extra 'flip table' at 0.2 s" in text
    assert "Not loaded: 29 videos of Kallax_Shelf_Drawer (no task for this furniture)." in text


@pytest.mark.realdata
def runs_follow_the_script(trial) -> bool:
    """Independently of the alignment: the trial's runs of non-null actions, in order, are its
    task's step actions (null left out, a step that repeats the previous step's action merged)."""
    script = [action for action, _ in itertools.groupby(a for a in trial.task.step_actions if a != NULL)]
    return [action for action, _ in itertools.groupby(trial.actions) if action != NULL] == script


def test_real_trials_following_the_script(shared_data):
    trials = load_dataset(shared_data)
    report = {task.task: task for task in deviation_report(trials)}
    following = {name: (task.n_following, task.n_trials) for name, task in report.items()}
    assert following == {
        name: (sum(runs_follow_the_script(t) for t in trials if t.task.name == name), sum(t.task.name == name for t in trials))
        for name in report
    }
    assert set(report) == {"ha4m_gear_train", "lack_coffee_table", "lack_side_table", "lack_tv_bench"}
    assert 0 < sum(task.n_following for task in report.values()) < len(trials)  # some follow, some deviate
    assert report["ha4m_gear_train"].mean_length_s == pytest.approx((2427 + 2655 + 2669) / 3 / 30)
    for task in report.values():
        assert sum(task.tally.values()) == sum(len(d.skipped) + len(d.extra) for d in task.deviating)
