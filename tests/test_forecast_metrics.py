"""Forecast metrics with known answers: the true time left, its errors, calibration."""

import numpy as np
import pytest

from stagetrack.metrics import calibration_counts, expected_calibration_error, forecast_errors, remaining_times


def test_remaining_times_count_down_to_each_step_end_and_to_the_last_step():
    steps = np.array([0, 0, 1, 1, 1, 3, 3])
    step_left, task_left = remaining_times(steps, fps=2.0, last_step=3)
    np.testing.assert_allclose(step_left, [1.0, 0.5, 1.5, 1.0, 0.5, np.nan, np.nan])
    np.testing.assert_allclose(task_left, [2.5, 2.0, 1.5, 1.0, 0.5, 0.0, 0.0])


def test_a_trial_cut_off_before_its_last_step_has_no_known_end():
    step_left, task_left = remaining_times(np.array([0, 1, 1, 2]), fps=1.0, last_step=3)
    np.testing.assert_allclose(step_left, [1.0, 2.0, 1.0, np.nan])
    assert np.isnan(task_left).all()


def test_forecast_errors_average_over_frames_where_both_are_defined():
    steps = np.array([0, 0, 1, 1, 2])
    errors = forecast_errors(steps, np.array([2.0, 1.0, np.nan, 0.0, np.nan]), np.full(5, 3.0), fps=1.0, last_step=2)
    # True step left: 2, 1, 2, 1, (last step); task left: 4, 3, 2, 1, 0.
    assert errors["step_left_mae_s"] == pytest.approx((0 + 0 + 1) / 3)
    assert errors["task_left_mae_s"] == pytest.approx((1 + 0 + 1 + 2 + 3) / 5)


def test_expected_calibration_error_of_a_known_case():
    confidence = np.array([0.95, 0.95, 0.95, 0.95, 0.55, 0.55, 1.0])
    correct = np.array([1, 1, 1, 0, 1, 0, 1])
    counts = calibration_counts(confidence, correct, n_bins=10)
    assert counts[:, 0].sum() == 7 and counts[9, 0] == 5 and counts[5, 0] == 2
    # Bin 9: accuracy 4/5 at mean confidence 0.96; bin 5: 1/2 at 0.55.
    expected = 100 * (5 / 7 * abs(0.8 - 0.96) + 2 / 7 * abs(0.5 - 0.55))
    assert expected_calibration_error(counts) == pytest.approx(expected)
    assert expected_calibration_error(calibration_counts(np.full(4, 0.75), [1, 1, 1, 0])) == pytest.approx(0.0)
    assert np.isnan(expected_calibration_error(np.zeros((10, 3))))
