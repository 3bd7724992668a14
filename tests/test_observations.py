"""The paper's simulated input: ideal actions with uniform substitution noise."""

import numpy as np
import pytest

from stagetrack.errors import DataError
from stagetrack.observations import add_noise, check_frames, simulated_input
from stagetrack.task import load_task
from stagetrack.trial import make_trial

TASK = load_task("lack_coffee_table")


def test_noise_rate_and_substitutions_are_always_other_actions():
    rng = np.random.default_rng(0)
    clean = rng.integers(0, TASK.n_actions, 200_000)
    noisy = add_noise(clean, TASK.n_actions, 0.3, rng)
    changed = noisy != clean
    assert changed.mean() == pytest.approx(0.3, abs=0.005)
    # Uniform over the other n-1 actions.
    offsets = (noisy[changed] - clean[changed]) % TASK.n_actions
    counts = np.bincount(offsets, minlength=TASK.n_actions)[1:]
    assert counts.min() / counts.max() > 0.95


def test_zero_noise_is_the_ideal_input_and_seeds_reproduce():
    trial = make_trial(TASK, "t", np.repeat([0, 3, 5, 3, 5, 0], 20), TASK.fps)
    assert np.array_equal(simulated_input(trial, 0.0, seed=1), trial.ideal_actions)
    assert np.array_equal(simulated_input(trial, 0.5, 7), simulated_input(trial, 0.5, 7))
    assert not np.array_equal(simulated_input(trial, 0.5, 7), simulated_input(trial, 0.5, 8))


def test_bad_noise_level_and_frame_mismatch_are_clear_errors():
    with pytest.raises(DataError, match=r"\[0, 1\]"):
        add_noise(np.zeros(3, int), 4, 1.5, np.random.default_rng(0))
    trial = make_trial(TASK, "scan7", np.zeros(10, int), TASK.fps, source="gt.json")
    with pytest.raises(DataError, match="preds.json: 9 frames of predictions for 'scan7'.*gt.json.* 10"):
        check_frames(trial, np.zeros(9), "preds.json")


def test_observations_that_do_not_fit_the_task_are_clear_errors():
    from stagetrack.durations import fit_durations
    from stagetrack.observations import check_observations
    from stagetrack.trackers import make_tracker

    trial = make_trial(TASK, "t", np.repeat([0, 3, 5, 3, 5, 0], 20), TASK.fps)
    np.testing.assert_array_equal(check_observations(TASK, trial.ideal_actions), trial.ideal_actions)
    with pytest.raises(DataError, match=r"action indices must lie in 0\.\.5 .*found 0\.\.9"):
        check_observations(TASK, np.array([0, 9]))
    with pytest.raises(DataError, match=r"\(frames, 6\) probabilities.*shape \(4, 3\)"):
        check_observations(TASK, np.zeros((4, 3)))
    fitted = fit_durations(TASK, [trial])
    for method in ("baseline", "hmm", "hmm-viterbi"):
        with pytest.raises(DataError, match="lack_coffee_table"):
            make_tracker(method, fitted).predict(np.full(5, 17))
