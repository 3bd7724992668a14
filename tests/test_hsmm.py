"""The hsmm: its filter against brute force over step paths, forecasts with known answers, lag, stability, saving."""

import itertools
import json
import math

import numpy as np
import pytest
from scipy.stats import nbinom

from stagetrack.durations import fit_durations
from stagetrack.errors import DataError
from stagetrack.observations import RecognizerOutputs, SimulatedNoise, add_noise
from stagetrack.task import Task
from stagetrack.trackers import make_tracker
from stagetrack.trackers.evidence import Evidence, VectorBank, fit_evidence
from stagetrack.trackers.hsmm import HSMM, OVERTIME_SCALE, RECOGNIZER_SHORT_STEP_BIAS, StreamBank
from stagetrack.trackers.phase_chain import MAX_SKIPS
from stagetrack.trial import make_trial

# Four steps at 2 fps: a step lasts a few frames, so every step path of a short trial can be listed.
TINY = Task(name="tiny", fps=2, actions={0: "null", 1: "a", 2: "b"}, steps=[0, 1, 2, 0])


def tiny_trials(n: int, seed: int = 0) -> list:
    """Trials of 1-4 frames per step; every fourth skips step 1, every fifth starts without the null step."""
    rng = np.random.default_rng(seed)
    trials = []
    for i in range(n):
        lengths = rng.integers(1, 5, TINY.n_steps)
        lengths[1] *= i % 4 != 3
        lengths[0] *= i % 5 != 4
        trials.append(make_trial(TINY, f"tiny-{i}", np.repeat(TINY.step_actions, lengths), TINY.fps))
    return trials


TRIALS = tiny_trials(20)
FITTED = fit_durations(TINY, TRIALS)
NOISY = SimulatedNoise(0.3, seed=1)


class Runs:
    """An input source whose errors come in runs of five frames (a recognizer's kind), hard or soft."""

    label = "runs"

    def __init__(self, soft: bool = False, covered=lambda trial: True) -> None:
        self.soft, self.key, self.covers = soft, ("runs", soft), covered

    def observations(self, trial):
        rng = np.random.default_rng(len(trial.name) + trial.n_frames)
        wrong = np.repeat(rng.random(trial.n_frames // 5 + 1) < 0.3, 5)[: trial.n_frames]
        actions = np.where(wrong, (trial.ideal_actions + 1) % TINY.n_actions, trial.ideal_actions)
        return 0.6 * np.eye(TINY.n_actions)[actions] + 0.4 * rng.dirichlet(np.ones(TINY.n_actions)) if self.soft else actions


def fitted_hsmm(source=NOISY, **params) -> HSMM:
    return make_tracker("hsmm", FITTED, **params).fit(TRIALS, source=source)


# -- brute force: the semi-Markov model written out over step paths ---------------------------------


def duration_pmf(tracker: HSMM, step: int, n_max: int) -> np.ndarray:
    """P(a visit to ``step`` lasts d frames), d = 0..n_max: negative binomial, plus a geometric overtime."""
    r, p = tracker.chain_.phases[step], tracker.chain_.exit[step]
    d = np.arange(n_max + 1)
    body = nbinom.pmf(d - r, r, p)
    tail_exit = 1.0 / max(OVERTIME_SCALE * tracker.durations_["mean_frames"][step], 1.0)
    extra = np.r_[0.0, tail_exit * (1 - tail_exit) ** np.arange(n_max)]
    overrun = np.convolve(body, extra)[: n_max + 1]
    return (1 - tracker.overtime) * body + tracker.overtime * overrun


def entry_probability(skip: list[float], last: int, before: int, after: int) -> float:
    """P(the step entered after leaving ``before`` (-1: at the start) is ``after``)."""
    skipped = range(before + 1, after)
    if after <= before or len(skipped) > MAX_SKIPS:
        return 0.0
    probability = math.prod(skip[s] for s in skipped)
    can_be_skipped = after < last and len(skipped) < MAX_SKIPS
    return probability * ((1 - skip[after]) if can_be_skipped else 1.0)


def path_probability(tracker: HSMM, path: tuple, likelihood: np.ndarray) -> float:
    """Joint probability of a step path (one step per frame) and the observations so far."""
    last = tracker.task.n_steps - 1
    skip = tracker.durations_["skip"]
    runs = [(step, len(list(group))) for step, group in itertools.groupby(path)]
    probability = entry_probability(skip, last, -1, runs[0][0])
    for (step, length), (following, _) in zip(runs, runs[1:]):
        probability *= duration_pmf(tracker, step, length)[length] * entry_probability(skip, last, step, following)
    step, length = runs[-1]
    if step != last:
        probability *= 1.0 - duration_pmf(tracker, step, length)[:length].sum()
    return probability * np.prod(likelihood[np.arange(len(path)), list(path)])


def brute_force_posteriors(tracker: HSMM, observations: np.ndarray, lag: int = 0) -> np.ndarray:
    """P(step at t | observations up to t + lag) for every frame t, by listing every monotone step path."""
    evidence = tracker.evidence_
    top = observations if observations.ndim == 1 else observations.argmax(axis=1)
    repeats = np.r_[False, top[1:] == top[:-1]]
    if observations.ndim == 1:
        fresh = evidence.emission[:, observations].T
    else:
        weights = observations / evidence.prior
        fresh = (weights / weights.sum(axis=1, keepdims=True)) @ evidence.emission.T
    likelihood = evidence.persistence * repeats[:, None] + (1 - evidence.persistence) * fresh
    if observations.ndim == 2:
        # Pooled with the evidence of the most probable action, counted as for hard input.
        counted, w = evidence.top, evidence.top_weight
        assert 0 < w < 1 and counted.top is None
        top_likelihood = counted.persistence * repeats[:, None] + (1 - counted.persistence) * counted.emission[:, top].T
        likelihood = likelihood ** (1 - w) * top_likelihood**w
    n_steps, n = tracker.task.n_steps, len(observations)
    posteriors = np.zeros((n, n_steps))
    for t in range(n):
        horizon = min(t + lag, n - 1) + 1
        for path in itertools.combinations_with_replacement(range(n_steps), horizon):
            posteriors[t, path[t]] += path_probability(tracker, path, likelihood[:horizon])
        posteriors[t] /= posteriors[t].sum()
    return posteriors


@pytest.mark.parametrize("source", [NOISY, Runs(), Runs(soft=True)], ids=["independent", "runs", "soft-runs"])
def test_the_filter_equals_brute_force_over_every_step_path(source):
    tracker = fitted_hsmm(source)
    assert (tracker.chain_.phases[:-1] > 1).any() and 0 < min(tracker.durations_["skip"][:-1])
    observations = source.observations(TRIALS[3])[:9]
    expected = brute_force_posteriors(tracker, observations)
    tracker.reset()
    for t, observation in enumerate(observations):
        tracker.update(observation if source.soft else int(observation))
        np.testing.assert_allclose(tracker.chain_.step_probabilities(tracker.posterior_), expected[t], atol=1e-9)


def test_fixed_lag_smoothing_equals_brute_force():
    lag = 3
    tracker = fitted_hsmm(lag_s=lag / TINY.fps)
    observations = add_noise(TRIALS[6].ideal_actions, TINY.n_actions, 0.3, np.random.default_rng(6))[:8]
    expected = brute_force_posteriors(tracker, observations, lag)
    estimates = tracker.predict_estimates(observations)
    np.testing.assert_array_equal(estimates.steps, expected.argmax(axis=1))
    np.testing.assert_allclose(estimates.confidence, expected.max(axis=1), atol=1e-9)
    # Online, the update at frame t reports frame t - lag, smoothed with the frames up to t.
    tracker.reset()
    reported = [tracker.update(int(o)) for o in observations]
    np.testing.assert_array_equal(reported[lag:], estimates.steps[: len(observations) - lag])
    assert not tracker.online and np.isnan(estimates.step_remaining_s).all()


# -- forecasts ----------------------------------------------------------------------------------------


def test_remaining_times_have_the_closed_form_answer_of_memoryless_steps():
    # Geometric durations forget the time already spent: the time left in a step is always its
    # mean, and the task's is the sum of the means of the step and of every later core step.
    tracker = fitted_hsmm(durations="geometric", skips=False)
    mean_s = np.asarray(tracker.durations_["mean_frames"]) / TINY.fps
    uniform = np.full(TINY.n_actions, 1.0 / TINY.n_actions)
    tracker.reset()
    tracker.update(uniform)
    estimate = tracker.estimate()
    assert estimate.step == 0 and estimate.confidence == pytest.approx(1.0)
    assert estimate.step_remaining_s == pytest.approx(mean_s[0])
    assert estimate.task_remaining_s == pytest.approx(mean_s[:-1].sum())
    np.testing.assert_allclose(estimate.step_starts_s, np.cumsum(mean_s[:-1]))


def test_time_left_at_a_step_start_is_the_fitted_mean_plus_the_expected_overtime():
    tracker = fitted_hsmm(skips=False, overtime=0.2)
    chain = tracker.chain_
    mean = np.asarray(FITTED.mean_s) * TINY.fps
    # An overrun, with probability overtime, lasts OVERTIME_SCALE means on average.
    expected = mean * (1 + tracker.overtime * OVERTIME_SCALE)
    np.testing.assert_allclose(chain.frames_to_step_end[chain.first_state[:-1]], expected[:-1])


def test_estimates_in_the_last_step_and_arrays_agree_with_the_online_estimates():
    tracker = fitted_hsmm()
    observations = NOISY.observations(TRIALS[0])
    estimates = tracker.predict_estimates(observations)
    tracker.reset()
    for t, observation in enumerate(observations):
        tracker.update(int(observation))
        e = tracker.estimate()
        assert e.step == estimates.steps[t]
        assert e.confidence == pytest.approx(estimates.confidence[t])
        assert e.task_remaining_s == pytest.approx(estimates.task_remaining_s[t])
        if e.step == TINY.n_steps - 1:
            assert e.step_remaining_s is None and e.step_starts_s == ()
        else:
            assert e.step_remaining_s == pytest.approx(estimates.step_remaining_s[t])
            assert len(e.step_starts_s) == TINY.n_steps - 1 - e.step
            assert np.all(np.diff(e.step_starts_s) > 0) and e.step_starts_s[0] == pytest.approx(e.step_remaining_s)
        json.dumps(e.to_dict())


def test_forecasts_do_not_depend_on_later_frames():
    tracker = fitted_hsmm()
    observations = NOISY.observations(TRIALS[1])
    changed = observations.copy()
    cut = len(observations) // 2
    changed[cut:] = (changed[cut:] + 1) % TINY.n_actions
    original, altered = tracker.predict_estimates(observations), tracker.predict_estimates(changed)
    for field in ("steps", "confidence", "step_remaining_s", "task_remaining_s"):
        np.testing.assert_array_equal(getattr(altered, field)[:cut], getattr(original, field)[:cut])


# -- long trials, soft input, many streams --------------------------------------------------------------


def test_a_one_hour_trial_stays_normalised_and_on_track():
    task = Task(name="hour", fps=30, actions={0: "null", 1: "a", 2: "b"}, steps=[0, 1, 2, 1, 0])
    rng = np.random.default_rng(3)
    minutes = [[2, 20, 15, 20, 3], [3, 18, 17, 19, 3], [1, 21, 16, 18, 4]]
    trials = [make_trial(task, f"hour-{i}", np.repeat(task.step_actions, np.multiply(m, 1800)), task.fps)
              for i, m in enumerate(minutes)]
    test = trials[2]
    assert test.n_frames >= 3600 * 30
    tracker = make_tracker("hsmm", fit_durations(task, trials[:2])).fit(trials[:2], source=SimulatedNoise(0.3))
    estimates = tracker.predict_estimates(SimulatedNoise(0.3, seed=rng.integers(100)).observations(test))
    assert np.isfinite(estimates.confidence).all() and np.isfinite(estimates.task_remaining_s).all()
    assert np.mean(estimates.steps == test.steps) > 0.99


def test_one_hot_soft_input_equals_hard_input_and_negative_probabilities_are_rejected():
    tracker = fitted_hsmm()
    observations = NOISY.observations(TRIALS[2])
    np.testing.assert_array_equal(tracker.predict(np.eye(TINY.n_actions)[observations]), tracker.predict(observations))
    tracker.reset()
    with pytest.raises(DataError, match="negative"):
        tracker.update(np.array([1.5, -0.5, 0.0]))


@pytest.mark.parametrize(("bias", "source"), [(0.0, NOISY), (2.0, NOISY), (0.0, Runs(soft=True))],
                         ids=["argmax", "biased", "pooled-soft-evidence"])
def test_the_stream_bank_runs_the_same_maths_as_single_trackers(bias, source):
    tracker = fitted_hsmm(source, short_step_bias=bias)
    assert (tracker.evidence_.top is not None) == source.soft
    n_frames = min(t.n_frames for t in TRIALS[:5])
    streams = [NOISY.observations(t)[:n_frames] for t in TRIALS[:5]]
    bank = StreamBank(tracker, len(streams))
    together = np.stack([bank.update(np.array(frame)) for frame in zip(*streams)], axis=1)
    for row, observations in zip(together, streams):
        np.testing.assert_array_equal(row, tracker.predict(observations))
    soft = np.stack([np.eye(TINY.n_actions)[o] * 0.8 + 0.2 / TINY.n_actions for o in streams], axis=1)
    bank.reset()
    together = np.stack([bank.update(frame) for frame in soft], axis=1)
    for row, k in zip(together, range(len(streams))):
        np.testing.assert_array_equal(row, tracker.predict(soft[:, k]))


@pytest.mark.parametrize(
    ("observations", "message"),
    [(np.array([0, 3]), "action indices must lie in 0..2"), (np.zeros((2, 2)), "expected \\(2,\\) action indices"),
     (np.full((2, 3), np.nan), "finite and non-negative")],
)
def test_the_stream_bank_rejects_bad_frames(observations, message):
    with pytest.raises(DataError, match=message):
        StreamBank(fitted_hsmm(), 2).update(observations)


# -- fitting, saving, parameters ------------------------------------------------------------------------


def test_persistence_is_near_zero_for_independent_noise_and_high_for_runs_of_errors():
    assert fitted_hsmm().evidence_.persistence < 0.1
    long_trials = [make_trial(TINY, f"long-{i}", np.repeat(TINY.step_actions, [20, 40, 40, 20]), TINY.fps) for i in range(4)]
    for soft in (False, True):
        tracker = make_tracker("hsmm", fit_durations(TINY, long_trials)).fit(long_trials, source=Runs(soft))
        assert tracker.evidence_.persistence > 0.6


def test_evidence_learns_from_the_trials_the_source_covers_or_else_from_the_labels():
    even = Runs(covered=lambda trial: int(trial.name.split("-")[1]) % 2 == 0)
    partly = fitted_hsmm(even)
    assert partly.trained_on_ == [t.name for t in TRIALS]
    covered = [t for t in TRIALS if even.covers(t)]
    expected = fit_evidence(TINY, covered, [even.observations(t) for t in covered])
    np.testing.assert_allclose(partly.evidence_.emission, expected.emission)
    labelled = fitted_hsmm(Runs(covered=lambda trial: False))
    np.testing.assert_allclose(labelled.evidence_.emission, fitted_hsmm(None).evidence_.emission)


@pytest.mark.parametrize("soft", [False, True])
def test_steps_with_the_same_action_share_their_evidence_unless_counted_per_step(soft):
    # Steps 0 and 3 of TINY are both null: only the step's action can make their evidence differ,
    # so counted apart their rows differ by sampling noise alone, which a long step would
    # accumulate into evidence for one repetition over the other.
    source = Runs(soft) if soft else NOISY
    shared = fitted_hsmm(source).evidence_.emission
    np.testing.assert_array_equal(shared[0], shared[3])
    assert not np.allclose(shared[0], shared[1])
    per_step = fitted_hsmm(source, emissions="per-step").evidence_.emission
    assert not np.array_equal(per_step[0], per_step[3])


def test_observations_sampled_from_the_evidence_follow_its_rows_and_persistence():
    emission = np.array([[0.9, 0.1, 0.0], [0.2, 0.0, 0.8]])
    steps = np.repeat([0, 1], 20_000)
    rng = np.random.default_rng(0)
    fresh = Evidence(emission, np.full(3, 1 / 3)).sample(steps, rng)
    for step in (0, 1):
        counts = np.bincount(fresh[steps == step], minlength=3) / 20_000
        np.testing.assert_allclose(counts, emission[step], atol=0.01)
    sticky = Evidence(emission, np.full(3, 1 / 3), persistence=0.9).sample(steps, rng)
    # A frame repeats with probability 0.9, and emits afresh the same action some of the time too.
    changes = np.mean(sticky[1:] != sticky[:-1])
    assert 0.1 * 0.15 < changes < 0.1 * 0.45
    assert np.mean(sticky[steps == 1] == 2) == pytest.approx(0.8, abs=0.03)


def test_a_vector_bank_shows_drawn_runs_as_stretches_of_the_recognizers_own_vectors():
    # One trial of labelled actions 1 1 1 1 2 2 2 2; the recognizer puts action 1 first on frames 0-2
    # and action 2 on frames 3-7 (frame 3, labelled 1, is a confusion).
    trial = make_trial(TINY, "real", np.repeat([1, 2], 4), TINY.fps)
    vectors = np.array([[0.1, 0.8, 0.1], [0.1, 0.7, 0.2], [0.2, 0.6, 0.2], [0.1, 0.4, 0.5],
                        [0.0, 0.1, 0.9], [0.1, 0.2, 0.7], [0.0, 0.3, 0.7], [0.1, 0.1, 0.8]])
    bank = VectorBank.of([trial], [vectors])
    rng = np.random.default_rng(0)
    drawn = np.array([1] * 7 + [2] * 3 + [0] * 2)
    labelled = np.array([1] * 7 + [1] * 3 + [0] * 2)
    dressed = bank.dress(drawn, labelled, rng)
    # Which real frame each row shows (the bank keeps float32, as the networks read it).
    real = vectors.astype(np.float32)
    rows = [int(np.flatnonzero((real == row).all(axis=1))[0]) if (real == row).all(axis=1).any() else -1
            for row in dressed]
    # Action 1 under label 1: stretches of the real run 0-2, each from a random frame to its end.
    assert all(0 <= r <= 2 for r in rows[:7])
    assert all(b == a + 1 for a, b in zip(rows[:6], rows[1:7]) if a != 2)
    # Action 2 under label 1: the one frame so labelled, frame 3, then on through its real run.
    assert rows[7] == 3 and all(3 <= r <= 7 for r in rows[7:10])
    # Action 0 never came first on the real trial: one-hot.
    np.testing.assert_array_equal(dressed[10:], [[1, 0, 0], [1, 0, 0]])


@pytest.mark.parametrize("soft", [False, True], ids=["top1", "probabilities"])
def test_fitted_parameters_round_trip_through_save_and_load(soft, tmp_path):
    tracker = fitted_hsmm(recognizer(soft), skips=False, temper=0.5)
    path = tracker.save(tmp_path / "model.json")
    loaded = HSMM.load(path, FITTED)
    assert loaded.get_params() == tracker.get_params() and loaded.trained_on_ == tracker.trained_on_
    assert loaded.short_step_bias_ == tracker.short_step_bias_ == RECOGNIZER_SHORT_STEP_BIAS
    np.testing.assert_allclose(loaded.evidence_.emission, tracker.evidence_.emission)
    assert loaded.evidence_.persistence == tracker.evidence_.persistence
    assert (loaded.evidence_.top is None) == (tracker.evidence_.top is None) == (not soft)
    observations = recognizer(soft).observations(TRIALS[4])
    for field in ("steps", "confidence", "step_remaining_s", "task_remaining_s"):
        np.testing.assert_array_equal(getattr(loaded.predict_estimates(observations), field),
                                      getattr(tracker.predict_estimates(observations), field))


def test_loading_a_bad_file_gives_one_clear_line(tmp_path):
    path = tmp_path / "bad.json"
    with pytest.raises(DataError, match="cannot read saved hsmm"):
        HSMM.load(path, FITTED)
    path.write_text("{not json")
    with pytest.raises(DataError, match="not a saved hsmm"):
        HSMM.load(path, FITTED)
    document = json.loads(fitted_hsmm().save(tmp_path / "good.json").read_text())
    path.write_text(json.dumps(document | {"task": "other"}))
    with pytest.raises(DataError, match="field 'task' is 'other', expected 'tiny'"):
        HSMM.load(path, FITTED)
    del document["evidence"]
    path.write_text(json.dumps(document))
    with pytest.raises(DataError, match="incomplete or malformed"):
        HSMM.load(path, FITTED)


def recognizer(soft: bool = False) -> RecognizerOutputs:
    """A recognizer's outputs of every tiny trial: errors in runs (the Runs source), as released files give them."""
    return RecognizerOutputs("runs", {t.name: Runs(soft).observations(t) for t in TRIALS}, soft)


def test_the_short_step_bias_is_automatic_for_recognizers_only():
    assert fitted_hsmm(recognizer()).short_step_bias_ == RECOGNIZER_SHORT_STEP_BIAS
    assert fitted_hsmm(NOISY).short_step_bias_ == fitted_hsmm(None).short_step_bias_ == 0.0
    assert fitted_hsmm(NOISY, short_step_bias=0.3).short_step_bias_ == 0.3


def test_the_reported_step_weighs_the_posterior_by_mean_duration_to_minus_the_bias():
    plain, biased = fitted_hsmm(NOISY, short_step_bias=0), fitted_hsmm(NOISY, short_step_bias=2.0)
    # A trial on which the bias changes the report (on most, both choose the same steps).
    changed = [o for o in map(NOISY.observations, TRIALS) if (biased.predict(o) != plain.predict(o)).any()]
    assert changed, "the bias changes the reported step on no trial"
    observations = changed[0]
    biased.reset()
    weights = np.asarray(biased.durations_["mean_frames"]) ** -2.0
    expected, reported = [], []
    for observation in observations:
        reported.append(biased.update(observation))
        probabilities = biased.chain_.step_probabilities(biased.posterior_)
        expected.append(int((probabilities * weights).argmax()))
        assert biased.confidence_ == pytest.approx(probabilities[reported[-1]])
    assert reported == expected
    np.testing.assert_array_equal(biased.predict_estimates(observations).steps, reported)


def test_skip_rates_are_counted_then_shrunk_towards_zero():
    # Step 1 is skipped in 5 of the 20 trials, step 2 in none: the task's pooled rate is 5 / 40.
    counted = fitted_hsmm(skip_shrinkage=0).durations_["skip"]
    shrunk = fitted_hsmm(skip_shrinkage=30).durations_["skip"]
    pooled = 5 / 40
    np.testing.assert_allclose(counted[1:3], [(5 + 5 * pooled) / 25, 5 * pooled / 25])
    np.testing.assert_allclose(shrunk[:-1], np.array(counted[:-1]) * 25 / 55)
    assert counted[-1] == shrunk[-1] == 0.0


@pytest.mark.parametrize(
    ("method", "params", "message"),
    [
        ("hsmm", {"durations": "weibull"}, "'durations' must be one of 'fitted', 'geometric', got 'weibull'"),
        ("hsmm", {"evidence": "magic"}, "'evidence' must be one of"),
        ("hsmm", {"emissions": "per-trial"}, "'emissions' must be one of 'per-action', 'per-step'"),
        ("hsmm", {"skips": "yes"}, "'skips' must be true or false"),
        ("hsmm", {"lag_s": -1}, "'lag_s' must be a number of seconds >= 0"),
        ("hsmm", {"lag_s": 10**400}, "'lag_s' must be a number of seconds >= 0"),  # beyond a float: no OverflowError
        ("hsmm", {"temper": 0}, "'temper' must be a number in \\(0, 1\\]"),
        ("hsmm", {"top_weight": 2}, "'top_weight' must be a number in \\[0, 1\\], got 2"),
        ("hsmm", {"overtime": 1.5}, "'overtime' must be a number in \\[0, 1\\)"),
        ("hsmm", {"skip_shrinkage": -5}, "'skip_shrinkage' must be a number of trials >= 0"),
        ("hsmm", {"short_step_bias": "big"}, "'short_step_bias' must be 'auto' or a number >= 0, got 'big'"),
        ("hsmm", {"short_step_bias": -1}, "'short_step_bias' must be 'auto' or a number >= 0"),
        ("hsmm[colour=red]", {}, "unexpected keyword argument 'colour'"),
        ("hsmm[lag_s]", {}, "expected parameters as name=value"),
    ],
)
def test_bad_parameters_give_one_clear_line(method, params, message):
    with pytest.raises(DataError, match=message):
        make_tracker(method, FITTED, **params)


def test_an_unfitted_tracker_says_so():
    with pytest.raises(DataError, match="not fitted yet"):
        make_tracker("hsmm", FITTED).update(0)
    with pytest.raises(DataError, match="not fitted yet"):
        make_tracker("hsmm", FITTED).estimate()
    with pytest.raises(DataError, match="not fitted yet"):
        make_tracker("hsmm", FITTED, lag_s=1.0).predict(np.zeros(5, dtype=int))
    with pytest.raises(DataError, match="no training trials of task 'tiny'"):
        make_tracker("hsmm", FITTED).fit([])


@pytest.mark.realdata
def test_the_readme_example_of_hsmm_runs(shared_data, tmp_path, monkeypatch):
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    example = next(block for block in re.findall(r"```python\n(.*?)```", readme, re.S) if "StreamBank" in block)
    # Run where the example's relative paths resolve: ../shared/data beside a scratch folder.
    (tmp_path / "shared").mkdir()
    (tmp_path / "shared" / "data").symlink_to(shared_data)
    (tmp_path / "repo").mkdir()
    monkeypatch.chdir(tmp_path / "repo")
    namespace = {}
    exec(compile(example, "README.md", "exec"), namespace)
    assert (tmp_path / "repo" / "hsmm.json").exists() and namespace["steps"].shape == (5000,)
    assert namespace["same"].get_params() == namespace["tracker"].get_params()


def test_clean_input_from_two_training_trials_keeps_its_evidence():
    # Two error-free trials of long steps and many actions (the real HA4M case): every repeat is
    # explained by the step's action itself, and the emissions must stay sharp rather than give
    # way to the persistence, which would leave no evidence at all.
    task = Task(name="long", fps=10, actions={a: f"a{a}" for a in range(12)}, steps=[0, *range(1, 12), 0])
    trials = [make_trial(task, f"long-{i}", np.repeat(task.step_actions, 100 + 10 * i), task.fps) for i in range(3)]
    tracker = make_tracker("hsmm", fit_durations(task, trials[:2])).fit(trials[:2])
    emission = tracker.evidence_.emission
    assert (emission[np.arange(task.n_steps), task.step_actions] > 0.9).all()
    assert (tracker.predict(trials[2].actions) == trials[2].steps).mean() > 0.95


def test_a_stream_bank_needs_an_hsmm_and_a_whole_number_of_streams():
    with pytest.raises(DataError, match="needs a fitted hsmm tracker, got Baseline"):
        StreamBank(make_tracker("baseline", FITTED), 3)
    for n_streams in (2.5, "3", True):
        with pytest.raises(DataError, match="n_streams must be an int"):
            StreamBank(fitted_hsmm(), n_streams)


def test_make_tracker_names_what_it_expected_for_a_task_or_a_path():
    for wrong in (TINY, "fitted.json"):
        with pytest.raises(DataError, match="expected a FittedTask"):
            make_tracker("hsmm", wrong)
