"""Per-trial scores of a step estimate against the step ground truth, all in percent (0..100).

Frame metrics (the paper's): frame accuracy and macro F1 over steps. Segment metrics (MS-TCN's
evaluation, Farha & Gall 2019): the edit score and F1@k on runs of equal step labels. Online
metrics (what a robot waiting for a step cares about): how late each step start is recognised,
and how often the estimate jumps back to an earlier step.

Every step is a class here, the null steps before and after the assembly included: whether the
worker has started or finished is part of what a tracker must tell, so there is no background
class to leave out of the segment metrics.

Forecast metrics (for trackers that estimate the time left, the paper's level 3): the mean absolute
error of the seconds left in the current step and in the task, and the calibration of the
posterior probability of the reported step (expected calibration error over equal-width bins).
"""

from __future__ import annotations

import numpy as np

SEGMENT_OVERLAPS = {"f1_10": 0.10, "f1_25": 0.25, "f1_50": 0.50}


def frame_accuracy(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Percent of frames whose predicted step is the true step."""
    y_true, y_pred = _pair(y_true, y_pred)
    return 100.0 * float(np.mean(y_true == y_pred))


def macro_f1(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """Unweighted mean of the per-step F1 scores, in percent.

    The mean runs over the steps present in the truth or the prediction (scikit-learn's default):
    a step that is neither true nor predicted anywhere in the trial says nothing about the tracker,
    while a step predicted but never true scores 0 (``zero_division=0``) and so costs what it should.
    """
    y_true, y_pred = _pair(y_true, y_pred)
    return f1_from_confusion(confusion(y_true, y_pred, int(max(y_true.max(), y_pred.max())) + 1))


def f1_from_confusion(matrix: np.ndarray) -> float:
    """Macro F1 (percent) of a confusion matrix, equal to scikit-learn's ``f1_score`` as above.

    Computed here from the counts because scikit-learn's input checks cost ~10 ms a call, which
    dominated whole benchmark runs; a test holds the two equal.
    """
    true, predicted = matrix.sum(axis=1), matrix.sum(axis=0)
    present = true + predicted > 0
    return 100.0 * float(np.mean(2 * np.diag(matrix)[present] / (true + predicted)[present]))


def segments(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Runs of equal labels: (label, start, end) arrays, ``end`` exclusive."""
    labels = np.asarray(labels)
    starts = np.flatnonzero(np.r_[True, labels[1:] != labels[:-1]])
    ends = np.r_[starts[1:], len(labels)]
    return labels[starts], starts, ends


def edit_score(y_true: np.ndarray, y_pred: np.ndarray) -> float:
    """MS-TCN's edit score: 1 - the normalised Levenshtein distance of the segment labels, in percent.

    The distance between the sequences of segment labels is divided by the longer one's length.
    """
    y_true, y_pred = _pair(y_true, y_pred)
    true_labels, pred_labels = segments(y_true)[0], segments(y_pred)[0]
    distance = _levenshtein(true_labels, pred_labels)
    return 100.0 * (1.0 - distance / max(len(true_labels), len(pred_labels)))


def f1_at_overlap(y_true: np.ndarray, y_pred: np.ndarray, overlap: float) -> float:
    """MS-TCN's segmental F1@k, in percent.

    Each predicted segment, in temporal order, is matched to the true segment of the same label
    with which its IoU is highest; it is a true positive if that IoU is at least ``overlap`` and the
    true segment has not been matched before, else a false positive. Unmatched true segments are
    false negatives. Segment ends are exclusive here; the reference code ends the last segment
    one frame early, which can only matter for a last segment of one or two frames.
    """
    y_true, y_pred = _pair(y_true, y_pred)
    return _segment_f1(*_best_matches(y_true, y_pred), overlap)


def start_delays(y_true: np.ndarray, y_pred: np.ndarray, fps: float) -> tuple[np.ndarray, int]:
    """Delays (s) of the detected step starts, and the number of true step starts.

    A true step start is the first frame of every true segment but the first. It is detected at the
    first frame inside that segment where the prediction is that step; a start never detected
    before the true segment ends has no delay and is left out of the array.
    """
    y_true, y_pred = _pair(y_true, y_pred)
    _, starts, _ = segments(y_true)
    segment_of_frame = np.cumsum(np.r_[False, y_true[1:] != y_true[:-1]])
    correct = np.flatnonzero(y_true == y_pred)
    # Within a true segment the true label is that segment's step, so the first correct frame of
    # each segment is where its start is detected.
    detected_segment, first = np.unique(segment_of_frame[correct], return_index=True)
    later = detected_segment > 0
    delays = (correct[first[later]] - starts[detected_segment[later]]) / fps
    return delays, len(starts) - 1


def mean_start_delay(y_true: np.ndarray, y_pred: np.ndarray, fps: float) -> float:
    """Mean delay (s) of the detected step starts; NaN when none is detected."""
    return _mean_or_nan(start_delays(y_true, y_pred, fps)[0])


def backward_jumps(y_pred: np.ndarray) -> int:
    """Number of frames at which the estimate goes back to an earlier step."""
    return int(np.count_nonzero(np.diff(np.asarray(y_pred)) < 0))


def trial_metrics(y_true: np.ndarray, y_pred: np.ndarray, fps: float) -> dict[str, float]:
    """Every metric of one trial: acc, f1, edit, f1_10, f1_25, f1_50, delay_s, detected, backward_jumps.

    ``detected`` is the percent of true step starts detected (NaN if the trial has a single step);
    ``delay_s`` their mean delay in seconds (NaN if none).
    """
    y_true, y_pred = _pair(y_true, y_pred)
    delays, n_starts = start_delays(y_true, y_pred, fps)
    matches = _best_matches(y_true, y_pred)
    return {
        "acc": frame_accuracy(y_true, y_pred),
        "f1": macro_f1(y_true, y_pred),
        "edit": edit_score(y_true, y_pred),
        **{key: _segment_f1(*matches, overlap) for key, overlap in SEGMENT_OVERLAPS.items()},
        "delay_s": _mean_or_nan(delays),
        "detected": 100.0 * len(delays) / n_starts if n_starts else float("nan"),
        "backward_jumps": float(backward_jumps(y_pred)),
    }


def remaining_times(y_true: np.ndarray, fps: float, last_step: int) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, the true seconds until the current step ends and until the last step begins.

    A step ends at the first frame of the next true segment. The last step never ends, and a
    segment cut off by the end of the trial has no known end: both are NaN. The time to the last
    step is 0 once it has begun, and NaN throughout a trial that never reaches it.
    """
    y_true = np.asarray(y_true, dtype=np.int64)
    labels, starts, ends = segments(y_true)
    frames = np.arange(len(y_true))
    segment_end = np.repeat(ends, ends - starts).astype(float)
    segment_end[np.repeat((labels == last_step) | (ends == len(y_true)), ends - starts)] = np.nan
    reached = np.flatnonzero(y_true == last_step)
    last_start = reached[0] if len(reached) else np.nan
    return (segment_end - frames) / fps, np.maximum(last_start - frames, 0.0) / fps


def forecast_errors(
    y_true: np.ndarray, step_left_s: np.ndarray, task_left_s: np.ndarray, fps: float, last_step: int
) -> dict[str, float]:
    """Mean absolute errors (s) of the estimated time left in the step and in the task.

    Each mean runs over the frames where both the truth (:func:`remaining_times`) and the
    estimate are defined, whatever step the tracker reports: it is the error a robot planning
    with the forecast would see. NaN when there are no such frames.
    """
    true_step, true_task = remaining_times(y_true, fps, last_step)
    return {
        "step_left_mae_s": _mean_or_nan(_finite(np.abs(np.asarray(step_left_s) - true_step))),
        "task_left_mae_s": _mean_or_nan(_finite(np.abs(np.asarray(task_left_s) - true_task))),
    }


def calibration_counts(confidence: np.ndarray, correct: np.ndarray, n_bins: int = 10) -> np.ndarray:
    """``(n_bins, 3)``: per equal-width confidence bin, the frames, the correct frames and the summed confidence."""
    confidence = np.asarray(confidence, dtype=float)
    bins = np.minimum((confidence * n_bins).astype(np.int64), n_bins - 1)
    return np.stack([
        np.bincount(bins, minlength=n_bins),
        np.bincount(bins, weights=np.asarray(correct, dtype=float), minlength=n_bins),
        np.bincount(bins, weights=confidence, minlength=n_bins),
    ], axis=1).astype(float)


def expected_calibration_error(counts: np.ndarray) -> float:
    """Expected calibration error (percent) of :func:`calibration_counts`: sum over bins of share × |accuracy - confidence|."""
    frames, correct, confidence = np.asarray(counts, dtype=float).T
    if frames.sum() == 0:
        return float("nan")
    return 100.0 * float(np.abs(correct - confidence).sum() / frames.sum())


def confusion(y_true: np.ndarray, y_pred: np.ndarray, n_steps: int) -> np.ndarray:
    """(n_steps, n_steps) frame counts: rows are true steps, columns predicted steps."""
    y_true, y_pred = _pair(y_true, y_pred)
    return np.bincount(y_true * n_steps + y_pred, minlength=n_steps * n_steps).reshape(n_steps, n_steps)


def _best_matches(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Per predicted segment, the true segment it matches best and their IoU; the number of true ones."""
    true_label, true_start, true_end = segments(y_true)
    pred_label, pred_start, pred_end = segments(y_pred)
    intersection = np.minimum(pred_end[:, None], true_end) - np.maximum(pred_start[:, None], true_start)
    union = np.maximum(pred_end[:, None], true_end) - np.minimum(pred_start[:, None], true_start)
    iou = intersection / union * (pred_label[:, None] == true_label)
    best = iou.argmax(axis=1)
    return best, iou[np.arange(len(best)), best], len(true_label)


def _segment_f1(best: np.ndarray, best_iou: np.ndarray, n_true: int, overlap: float) -> float:
    # The first hit on a true segment takes it; later hits on it are false positives.
    true_positives = len(np.unique(best[best_iou >= overlap]))
    if true_positives == 0:
        return 0.0
    precision, recall = true_positives / len(best), true_positives / n_true
    return 100.0 * 2 * precision * recall / (precision + recall)


def _levenshtein(a: np.ndarray, b: np.ndarray) -> int:
    """Edit distance between two label sequences, one DP row per element of the shorter one."""
    if len(a) > len(b):
        a, b = b, a
    columns = np.arange(len(b) + 1)
    row = columns.copy()
    for i, label in enumerate(a, start=1):
        substitute_or_delete = np.minimum(row[:-1] + (b != label), row[1:] + 1)
        # Insertions chain along the row: D[i, j] = min over k <= j of (candidate[k] + j - k).
        candidate = np.r_[i, substitute_or_delete]
        row = np.minimum.accumulate(candidate - columns) + columns
    return int(row[-1])


def _finite(values: np.ndarray) -> np.ndarray:
    return values[np.isfinite(values)]


def _mean_or_nan(values: np.ndarray) -> float:
    return float(values.mean()) if len(values) else float("nan")


def _pair(y_true: np.ndarray, y_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y_true, y_pred = np.asarray(y_true, dtype=np.int64), np.asarray(y_pred, dtype=np.int64)
    if y_true.ndim != 1 or y_true.shape != y_pred.shape or len(y_true) == 0:
        raise ValueError(
            "expected two non-empty 1-d step label arrays of equal length, "
            f"got shapes {y_true.shape} and {y_pred.shape}"
        )
    return y_true, y_pred
