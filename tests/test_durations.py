"""Per-step duration statistics fitted on training trials."""

import numpy as np
import pytest

from stagetrack.durations import FittedTask, fit_durations
from stagetrack.errors import DataError
from stagetrack.task import Task
from stagetrack.trial import make_trial

TOY = Task(name="toy", fps=10, actions={0: "null", 1: "a", 2: "b"}, steps=[0, 1, 2, 0])


def trial(name, lengths):
    actions = np.concatenate([np.full(n, a) for a, n in zip([0, 1, 2, 0], lengths)])
    return make_trial(TOY, name, actions, TOY.fps)


def test_mean_and_std_in_seconds_over_training_trials():
    fitted = fit_durations(TOY, [trial("t1", [10, 20, 30, 10]), trial("t2", [10, 40, 30, 10])])
    assert fitted.mean_s == pytest.approx([1.0, 3.0, 3.0, 1.0])
    assert fitted.std_s[1] == pytest.approx(np.std([2.0, 4.0], ddof=1))
    # No spread measured: one frame is the floor.
    assert fitted.std_s[2] == pytest.approx(0.1)
    assert fitted.trained_on == ["t1", "t2"]


def test_a_step_seen_once_gets_a_relative_spread_and_unseen_steps_borrow():
    fitted = fit_durations(TOY, [trial("t1", [10, 20, 0, 10])])
    assert fitted.std_s[1] == pytest.approx(0.3 * 2.0)
    assert np.isfinite(fitted.mean_s[2]) and fitted.mean_s[2] > 0


def test_save_and_load_round_trip(tmp_path):
    fitted = fit_durations(TOY, [trial("t1", [10, 20, 30, 10])])
    fitted.save(tmp_path / "fitted.json")
    assert FittedTask.load(tmp_path / "fitted.json") == fitted
    (tmp_path / "bad.json").write_text('{"task": {}}')
    with pytest.raises(DataError, match="bad.json: invalid fitted task"):
        FittedTask.load(tmp_path / "bad.json")


def test_no_training_trials_is_an_error():
    with pytest.raises(DataError, match="no training trials"):
        fit_durations(TOY, [])
