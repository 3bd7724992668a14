"""Known answers of the paper's Algorithms 1 and 2 on hand-made observation sequences."""

import numpy as np
import pytest
from scipy.stats import norm

from stagetrack.durations import FittedTask
from stagetrack.errors import DataError
from stagetrack.task import Task
from stagetrack.trackers.baseline import Baseline, BaselineProb, completion_times

# Action ids equal action indices here. Steps 2 and 3 repeat action 2.
TASK = Task(name="toy", actions={0: "null", 1: "a", 2: "b", 3: "c"}, steps=[0, 1, 2, 2, 3, 0], fps=8)
# At 8 fps a frame is 0.125 s, exact in binary, so times reach 0 without rounding residue.
DT = 0.125


def fitted(mean_s=(100.0, 1.0, 1.0, 1.0, 1.0, 100.0), std_s=(1.0,) * 6) -> FittedTask:
    return FittedTask(task=TASK, mean_s=list(mean_s), std_s=list(std_s), n_trials=1)


def run(tracker, observations) -> list[int]:
    tracker.reset()
    return [tracker.update(o) for o in observations]


def test_baseline_advances_on_the_third_frame_of_the_next_action():
    assert run(Baseline(fitted()), [0, 0, 1, 1, 1]) == [0, 0, 0, 0, 1]


def test_baseline_needs_three_frames_in_a_row():
    assert run(Baseline(fitted()), [1, 1, 0, 1, 1, 3, 1, 1, 1]) == [0, 0, 0, 0, 0, 0, 0, 0, 1]


def test_baseline_cannot_confirm_before_three_observations_exist():
    assert run(Baseline(fitted()), [1, 1]) == [0, 0]
    assert run(Baseline(fitted()), [1, 1, 1]) == [0, 0, 1]


def test_baseline_moves_through_a_repeated_action_when_time_runs_out():
    # Step 2 (action b, mean 1 s = 8 frames) is entered on the third b frame (index 5), which with
    # the two before it counts 3 frames; 5 more use up its time (index 10); the next frame moves on.
    observations = [1, 1, 1] + [2] * 9
    outputs = run(Baseline(fitted()), observations)
    assert outputs == [0, 0, 1, 1, 1, 2, 2, 2, 2, 2, 2, 3]


def test_baseline_counts_time_only_on_frames_of_the_current_action():
    tracker = Baseline(fitted())
    run(tracker, [1, 1, 1, 0, 3, 1, 0])
    # Entering step 1 costs 3 frames; of the next four, one shows action 1.
    assert tracker.step_ == 1
    assert tracker.time_left_[1] == pytest.approx(1.0 - 4 * DT)
    assert tracker.time_left_[2] == 1.0


def test_baseline_never_moves_past_the_last_step():
    observations = [1] * 3 + [2] * 20 + [3] * 3 + [0] * 3 + [1, 1, 1, 2, 2, 2, 0, 0, 0]
    outputs = run(Baseline(fitted()), observations)
    assert outputs[25] == 4
    assert outputs[28:] == [5] * 10


def test_baseline_takes_the_most_probable_action_of_a_soft_observation():
    soft = np.eye(TASK.n_actions)[[1, 1, 1]] * 0.6 + 0.1
    assert run(Baseline(fitted()), list(soft)) == [0, 0, 1]


def readonly(vector: np.ndarray) -> np.ndarray:
    vector = vector.copy()
    vector.flags.writeable = False
    return vector


@pytest.mark.parametrize("tracker_class", [Baseline, BaselineProb])
@pytest.mark.parametrize(
    "as_vector",
    [
        lambda v: v.astype(np.float32),
        lambda v: (v > 0.5).astype(np.int64),  # one-hot ints
        lambda v: v > 0.5,  # one-hot bools
        lambda v: np.stack([v, v], axis=1)[:, 0],  # a strided view
        readonly,
        # numba cannot compile for these: the full check converts them.
        lambda v: v.astype(object),
        lambda v: v.astype(np.float16),
        lambda v: v.astype(">f8"),  # big-endian
    ],
)
def test_rule_trackers_read_every_vector_the_full_check_accepts_alike(tracker_class, as_vector):
    actions = [1, 1, 1, 2, 2, 2, 3, 3, 3, 0, 0, 0]
    soft = np.eye(TASK.n_actions)[actions] * 0.6 + 0.1
    expected = run(tracker_class(fitted()), actions)
    assert run(tracker_class(fitted()), [as_vector(v) for v in soft]) == expected


def test_a_dtype_numba_cannot_compile_for_reaches_it_once_then_is_converted_first(monkeypatch):
    import stagetrack.trackers.baseline as baseline

    seen = []
    compiled = baseline.most_probable_action
    monkeypatch.setattr(baseline, "most_probable_action", lambda v, n: seen.append(v.dtype) or compiled(v, n))
    soft = np.eye(TASK.n_actions, dtype=np.float16)[[1, 1, 1, 2, 2, 2]]
    assert run(Baseline(fitted()), list(soft)) == run(Baseline(fitted()), [1, 1, 1, 2, 2, 2])
    # numba would try (and fail) to compile for float16 on every frame; it is asked once.
    assert seen.count(np.dtype(np.float16)) == 1 and seen.count(np.dtype(np.float64)) == len(soft) - 1


def test_prob_advances_when_time_in_step_reaches_the_mean_at_threshold_one_half():
    # Threshold 0.5: the CDF reaches it at the mean, here 1 s = 8 frames. Entering step 1 counts
    # 3 frames (index 2); five more frames of any action reach 1 s at index 7.
    tracker = BaselineProb(fitted(), threshold=0.5)
    outputs = run(tracker, [1, 1, 1, 1, 0, 3, 1, 1, 2])
    assert outputs == [0, 0, 1, 1, 1, 1, 1, 2, 2]
    assert tracker.time_in_step_ == DT


def test_prob_advances_when_the_cdf_crosses_the_default_threshold():
    std = 0.25
    crossing = 1.0 + std * norm.ppf(0.9)  # 1.32 s: the 11th frame of step 1
    tracker = BaselineProb(fitted(std_s=(1.0, std, 1.0, 1.0, 1.0, 1.0)))
    outputs = run(tracker, [1] * 14)
    first = outputs.index(2)
    assert first == 2 + int(np.ceil(crossing / DT)) - 3
    assert norm.cdf((first - 2 + 3) * DT, 1.0, std) >= 0.9 > norm.cdf((first - 2 + 2) * DT, 1.0, std)


def test_prob_counts_no_time_before_the_first_step_starts():
    tracker = BaselineProb(fitted(mean_s=(0.5, 1.0, 1.0, 1.0, 1.0, 1.0)))
    run(tracker, [3, 1, 3, 2] * 5)
    assert (tracker.step_, tracker.time_in_step_, tracker.started_) == (0, 0.0, False)
    tracker.update(0)
    assert (tracker.time_in_step_, tracker.started_) == (DT, True)


def test_prob_never_moves_past_the_last_step():
    tracker = BaselineProb(fitted(mean_s=(0.5,) * 6, std_s=(0.1,) * 6))
    assert run(tracker, [0] * 100)[-1] == TASK.n_steps - 1


def test_precomputed_completion_times_agree_with_the_normal_cdf():
    task_fit = fitted(mean_s=(3.0, 1.0, 2.5, 0.7, 4.0, 9.0), std_s=(0.5, 0.1, 1.0, 0.3, 2.0, 0.2))
    times = np.linspace(0.0, 15.0, 3001)
    mean, std = np.array(task_fit.mean_s)[:, None], np.array(task_fit.std_s)[:, None]
    for threshold in (0.6, 0.9, 0.99):
        crossing = completion_times(task_fit, threshold)[:, None]
        away_from_boundary = np.abs(times - crossing) > 1e-9
        by_cdf = norm.cdf(times, mean, std) >= threshold
        np.testing.assert_array_equal((times >= crossing)[away_from_boundary], by_cdf[away_from_boundary])


def algorithm_2_with_cdf(task_fit: FittedTask, observations, threshold=0.9) -> list[int]:
    """Algorithm 2 transcribed line by line, T counting up, with norm.cdf at every frame."""
    actions = list(task_fit.task.step_actions)
    step, time, started, outputs = 0, 0.0, False, []
    for t, obs in enumerate(observations):
        last_three_next = (
            step + 1 < len(actions) and t >= 2 and all(o == actions[step + 1] for o in observations[t - 2 : t + 1])
        )
        if obs == actions[step]:
            time, started = time + DT, True
        elif last_three_next:
            step, time, started = step + 1, 3 * DT, True
        elif started:
            time += DT
        if started and step + 1 < len(actions):
            if norm.cdf(time, task_fit.mean_s[step], task_fit.std_s[step]) >= threshold:
                step, time = step + 1, 0.0
        outputs.append(step)
    return outputs


@pytest.mark.parametrize("seed", range(5))
def test_prob_equals_the_per_frame_cdf_transcription(seed):
    rng = np.random.default_rng(seed)
    task_fit = fitted(mean_s=rng.uniform(0.5, 3.0, 6), std_s=rng.uniform(0.05, 1.0, 6))
    ideal = np.repeat(TASK.step_actions, rng.integers(5, 30, TASK.n_steps))
    noisy = np.where(rng.random(len(ideal)) < 0.2, rng.integers(0, TASK.n_actions, len(ideal)), ideal).tolist()
    outputs = run(BaselineProb(task_fit), noisy)
    assert outputs == algorithm_2_with_cdf(task_fit, noisy)
    assert outputs[-1] > 0


@pytest.mark.parametrize("threshold", [0.0, -0.1, 1.5, "high", float("nan")])
def test_prob_rejects_a_threshold_outside_the_unit_interval(threshold):
    with pytest.raises(DataError, match=r"baseline-prob: parameter 'threshold' must be a number in \(0, 1\], got "):
        BaselineProb(fitted(), threshold=threshold)

