"""Metrics on tiny hand-made step sequences whose scores can be worked out by hand."""

import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stagetrack.metrics import (
    backward_jumps,
    confusion,
    edit_score,
    f1_at_overlap,
    frame_accuracy,
    macro_f1,
    mean_start_delay,
    segments,
    start_delays,
    trial_metrics,
)

KEYS = ["acc", "f1", "edit", "f1_10", "f1_25", "f1_50", "delay_s", "detected", "backward_jumps"]


def test_perfect_prediction_scores_100_everywhere():
    steps = np.array([0, 0, 1, 1, 1, 2, 2, 3])
    scores = trial_metrics(steps, steps, fps=30)
    assert list(scores) == KEYS
    for key in ["acc", "f1", "edit", "f1_10", "f1_25", "f1_50", "detected"]:
        assert scores[key] == pytest.approx(100.0), key
    assert scores["delay_s"] == 0.0
    assert scores["backward_jumps"] == 0


def test_one_frame_late_prediction_is_late_by_one_frame_at_every_start():
    truth = np.array([0, 0, 0, 1, 1, 1, 2, 2, 2])
    late = np.array([0, 0, 0, 0, 1, 1, 1, 2, 2])
    delays, n_starts = start_delays(truth, late, fps=10)
    np.testing.assert_allclose(delays, [0.1, 0.1])
    assert n_starts == 2
    assert mean_start_delay(truth, late, fps=10) == pytest.approx(0.1)
    scores = trial_metrics(truth, late, fps=10)
    assert scores["acc"] == pytest.approx(700 / 9)
    assert scores["detected"] == 100.0
    # The segments are the same, only shifted: the edit score does not see the delay.
    assert scores["edit"] == 100.0


def test_undetected_start_is_left_out_and_early_entry_counts_as_on_time():
    truth = np.array([0, 0, 1, 1, 2, 2, 3, 3])
    predicted = np.array([0, 0, 0, 0, 3, 2, 3, 3])  # step 1 never seen; step 3 entered early
    delays, n_starts = start_delays(truth, predicted, fps=2)
    np.testing.assert_allclose(delays, [0.5, 0.0])
    assert n_starts == 3
    assert trial_metrics(truth, predicted, fps=2)["detected"] == pytest.approx(200 / 3)


def test_a_single_step_trial_has_no_starts_to_detect():
    scores = trial_metrics(np.zeros(5, int), np.zeros(5, int), fps=30)
    assert np.isnan(scores["delay_s"]) and np.isnan(scores["detected"])
    assert np.isnan(mean_start_delay(np.zeros(5, int), np.ones(5, int), fps=30))


def test_frame_accuracy_and_macro_f1_by_hand():
    truth, predicted = np.array([0, 0, 1, 1]), np.array([0, 0, 0, 1])
    assert frame_accuracy(truth, predicted) == 75.0
    # step 0: P 2/3, R 1 -> F1 0.8; step 1: P 1, R 1/2 -> F1 2/3.
    assert macro_f1(truth, predicted) == pytest.approx(100 * (0.8 + 2 / 3) / 2)


def test_macro_f1_counts_spurious_steps_but_not_absent_ones():
    truth, predicted = np.array([5, 5, 5, 5]), np.array([5, 5, 5, 7])
    # step 5: P 1, R 3/4 -> F1 6/7; step 7 predicted, never true -> 0; steps 0..4 and 6 absent.
    assert macro_f1(truth, predicted) == pytest.approx(100 * (6 / 7) / 2)


def test_segments_are_runs_with_exclusive_ends():
    labels, starts, ends = segments(np.array([3, 3, 1, 1, 1, 3]))
    np.testing.assert_array_equal(labels, [3, 1, 3])
    np.testing.assert_array_equal(starts, [0, 2, 5])
    np.testing.assert_array_equal(ends, [2, 5, 6])


def test_edit_score_of_a_missed_segment():
    truth = np.array([0, 0, 1, 1, 2, 2, 3, 3])
    skipped = np.array([0, 0, 2, 2, 2, 2, 3, 3])  # segments 0 2 3 against 0 1 2 3: one deletion
    assert edit_score(truth, skipped) == pytest.approx(75.0)
    back_and_forth = np.array([0, 1, 0, 1, 2])  # 0 1 0 1 2 against 0 1 2: two insertions out of 5
    assert edit_score(np.array([0, 0, 1, 1, 2]), back_and_forth) == pytest.approx(60.0)


def test_f1_at_overlap_by_hand():
    truth = np.repeat([0, 1, 2], 4)
    predicted = np.repeat([0, 1, 2], [2, 6, 4])  # IoUs with the true segments: 2/4, 4/6, 1
    for overlap in (0.10, 0.25, 0.50):
        assert f1_at_overlap(truth, predicted, overlap) == pytest.approx(100.0)
    assert f1_at_overlap(truth, predicted, 0.6) == pytest.approx(200 / 3)  # tp 2, fp 1, fn 1
    assert f1_at_overlap(truth, predicted, 0.7) == pytest.approx(100 / 3)  # tp 1, fp 2, fn 2


def test_f1_at_overlap_matches_each_true_segment_once():
    truth = np.zeros(10, int)
    split = np.array([0] * 5 + [1] + [0] * 4)  # both 0-segments overlap the one true segment
    # tp 1; fp 2 (the wrong label, and the second hit on a matched segment); fn 0 -> P 1/3, R 1.
    assert f1_at_overlap(truth, split, 0.25) == pytest.approx(50.0)


def test_backward_jumps_counts_each_step_back():
    assert backward_jumps(np.array([0, 1, 2, 1, 2, 3, 0, 3])) == 2
    assert backward_jumps(np.array([0, 0, 1, 1])) == 0


def test_confusion_counts_frames_by_true_and_predicted_step():
    matrix = confusion(np.array([0, 0, 1, 2]), np.array([0, 1, 1, 1]), n_steps=4)
    expected = np.zeros((4, 4), int)
    expected[0, 0], expected[0, 1], expected[1, 1], expected[2, 1] = 1, 1, 1, 1
    np.testing.assert_array_equal(matrix, expected)


def test_mismatched_lengths_are_refused():
    with pytest.raises(ValueError, match="equal length"):
        trial_metrics(np.zeros(3, int), np.zeros(4, int), fps=30)


def _edit_distance(a: list[int], b: list[int]) -> int:
    previous = list(range(len(b) + 1))
    for i, x in enumerate(a, start=1):
        current = [i]
        for j, y in enumerate(b, start=1):
            current.append(min(previous[j] + 1, current[j - 1] + 1, previous[j - 1] + (x != y)))
        previous = current
    return previous[-1]


@given(
    st.lists(st.integers(0, 3), min_size=1, max_size=30),
    st.lists(st.integers(0, 3), min_size=1, max_size=30),
)
def test_edit_score_agrees_with_the_textbook_recursion(truth, predicted):
    n = min(len(truth), len(predicted))
    truth, predicted = np.array(truth[:n]), np.array(predicted[:n])
    true_runs, predicted_runs = list(segments(truth)[0]), list(segments(predicted)[0])
    longer = max(len(true_runs), len(predicted_runs))
    expected = 100 * (1 - _edit_distance(true_runs, predicted_runs) / longer)
    assert edit_score(truth, predicted) == pytest.approx(expected)


def test_a_long_noisy_trial_is_scored_in_milliseconds():
    rng = np.random.default_rng(0)
    truth = np.repeat(np.arange(19), 264)[:5000]
    predicted = np.where(rng.random(5000) < 0.3, rng.integers(0, 19, 5000), truth)
    trial_metrics(truth, predicted, fps=30)
    timings = []
    for _ in range(5):
        start = time.perf_counter()
        trial_metrics(truth, predicted, fps=30)
        timings.append(time.perf_counter() - start)
    # Typically ~4 ms; the bound leaves room for a busy machine.
    assert np.median(timings) < 0.05


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=60))
def test_macro_f1_and_confusion_equal_scikit_learn(pairs):
    from sklearn.metrics import confusion_matrix, f1_score

    y_true, y_pred = np.array(pairs).T
    assert macro_f1(y_true, y_pred) == pytest.approx(100 * f1_score(y_true, y_pred, average="macro", zero_division=0))
    assert np.array_equal(confusion(y_true, y_pred, 7), confusion_matrix(y_true, y_pred, labels=range(7)))
