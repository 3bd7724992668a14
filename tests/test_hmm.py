"""The paper's fixed HMM: its matrices, the forward filter against hmmlearn, and the Viterbi reference."""

import numpy as np
import pytest

from stagetrack.durations import FittedTask
from stagetrack.errors import DataError
from stagetrack.task import load_task
from stagetrack.trackers.hmm import HMMFilter, HMMViterbi, transition_matrix

TASK = load_task("ha4m_gear_train")
FITTED = FittedTask(task=TASK, mean_s=[1.0] * TASK.n_steps, std_s=[0.3] * TASK.n_steps, n_trials=1)


def noisy_walk(seed: int, n_frames: int = 120) -> np.ndarray:
    """Actions of the steps in order, a few frames each, with a fifth of the frames replaced at random."""
    rng = np.random.default_rng(seed)
    ideal = np.repeat(TASK.step_actions, rng.integers(2, 12, TASK.n_steps))[:n_frames]
    return np.where(rng.random(len(ideal)) < 0.2, rng.integers(0, TASK.n_actions, len(ideal)), ideal)


def test_transitions_follow_the_paper():
    transitions = HMMFilter(FITTED).model_.transmat_
    n = TASK.n_steps
    np.testing.assert_allclose(transitions.sum(axis=1), 1.0)
    np.testing.assert_allclose(transitions[0, :4], [0.7, 0.225, 0.075, 0.0])
    np.testing.assert_allclose(transitions[n - 2, n - 2 :], [0.7, 0.3])
    assert transitions[n - 1, n - 1] == pytest.approx(1.0)
    assert np.all(np.tril(transitions, -1) == 0.0)


def test_transition_matrix_folds_jumps_past_the_end_into_the_last_step():
    np.testing.assert_allclose(
        transition_matrix(3, (0.5, 0.3, 0.2)), [[0.5, 0.3, 0.2], [0.0, 0.5, 0.5], [0.0, 0.0, 1.0]]
    )


def test_emissions_and_start_follow_the_paper():
    model = HMMFilter(FITTED).model_
    emissions = model.emissionprob_
    np.testing.assert_allclose(emissions.sum(axis=1), 1.0)
    np.testing.assert_allclose(emissions[np.arange(TASK.n_steps), TASK.step_actions], 0.7)
    other = np.ones_like(emissions, dtype=bool)
    other[np.arange(TASK.n_steps), TASK.step_actions] = False
    np.testing.assert_allclose(emissions[other], 0.3 / (TASK.n_actions - 1))
    np.testing.assert_array_equal(model.startprob_, np.eye(TASK.n_steps)[0])


@pytest.mark.parametrize(
    ("seed", "params"), [(0, {}), (1, {}), (2, {"p_stay": 0.5, "p_next": 0.3, "p_skip": 0.2, "p_match": 0.6})]
)
def test_filtered_posterior_equals_hmmlearn_at_every_frame(seed, params):
    tracker = HMMFilter(FITTED, **params)
    observations = noisy_walk(seed)
    X = observations.reshape(-1, 1)
    for t, observation in enumerate(observations):
        step = tracker.update(observation)
        expected = tracker.model_.predict_proba(X[: t + 1])[-1]
        np.testing.assert_allclose(tracker.posterior_, expected, atol=1e-8)
        assert step == int(np.argmax(expected))


def test_one_hot_soft_observations_equal_hard_ones():
    observations = noisy_walk(3)
    hard_steps = HMMFilter(FITTED).predict(observations)
    soft_tracker = HMMFilter(FITTED)
    soft_steps = soft_tracker.predict(np.eye(TASK.n_actions)[observations])
    np.testing.assert_array_equal(soft_steps, hard_steps)
    assert hard_steps[-1] > hard_steps[0]


def test_an_uninformative_soft_observation_only_propagates_the_belief():
    tracker = HMMFilter(FITTED)
    uniform = np.full(TASK.n_actions, 1.0 / TASK.n_actions)
    for _ in range(4):
        tracker.update(uniform)
    transitions = tracker.model_.transmat_
    np.testing.assert_allclose(tracker.posterior_, tracker.model_.startprob_ @ np.linalg.matrix_power(transitions, 3))


def test_a_soft_observation_weighs_the_emission_likelihoods():
    tracker = HMMFilter(FITTED)
    soft = np.zeros(TASK.n_actions)
    soft[[0, 1]] = 0.5
    tracker.update(soft)
    tracker.update(soft)
    emissions, transitions = tracker.model_.emissionprob_, tracker.model_.transmat_
    likelihood = 0.5 * emissions[:, 0] + 0.5 * emissions[:, 1]
    expected = (tracker.model_.startprob_ * likelihood) @ transitions * likelihood
    np.testing.assert_allclose(tracker.posterior_, expected / expected.sum())


def test_a_soft_observation_without_mass_is_rejected():
    with pytest.raises(DataError, match="no mass over the task.s actions, so no step has a probability"):
        HMMFilter(FITTED).update(np.zeros(TASK.n_actions))


def test_reset_restores_the_start_distribution():
    tracker = HMMFilter(FITTED)
    tracker.predict(noisy_walk(4))
    tracker.reset()
    np.testing.assert_array_equal(tracker.posterior_, tracker.model_.startprob_)
    assert tracker.n_frames_ == 0


def log_parameters(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    with np.errstate(divide="ignore"):
        return np.log(model.startprob_), np.log(model.transmat_), np.log(model.emissionprob_)


def best_log_probability(model, actions: np.ndarray) -> float:
    """The largest joint log-probability of any step path with the actions: Viterbi's recursion, written out."""
    log_start, log_transitions, log_emissions = log_parameters(model)
    best = log_start + log_emissions[:, actions[0]]
    for action in actions[1:]:
        best = (best[:, None] + log_transitions).max(axis=0) + log_emissions[:, action]
    return best.max()


def path_log_probability(model, path: np.ndarray, actions: np.ndarray) -> float:
    log_start, log_transitions, log_emissions = log_parameters(model)
    return log_start[path[0]] + log_transitions[path[:-1], path[1:]].sum() + log_emissions[path, actions].sum()


@pytest.mark.parametrize("seed", range(3))
def test_viterbi_path_is_a_most_probable_one(seed):
    tracker = HMMViterbi(FITTED)
    observations = noisy_walk(seed)
    steps = tracker.predict(observations)
    # Equally probable paths may tie, so the path's probability is compared, not the path itself.
    assert path_log_probability(tracker.model_, steps, observations) == pytest.approx(
        best_log_probability(tracker.model_, observations), rel=1e-12
    )
    # The left-to-right chain moves forward by at most two steps a frame.
    assert set(np.diff(steps)) <= {0, 1, 2}


def test_viterbi_reduces_a_soft_observation_to_its_most_probable_action():
    tracker = HMMViterbi(FITTED)
    observations = noisy_walk(5)
    favoured = (observations + 1) % TASK.n_actions
    soft = 0.4 * np.eye(TASK.n_actions)[observations] + 0.6 * np.eye(TASK.n_actions)[favoured]
    steps = tracker.predict(soft)
    np.testing.assert_array_equal(steps, tracker.predict(favoured))
    assert not np.array_equal(steps, tracker.predict(observations))


def test_viterbi_is_offline_only():
    tracker = HMMViterbi(FITTED)
    assert not tracker.online
    with pytest.raises(TypeError, match="offline reference decoder"):
        tracker.update(0)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"p_stay": 0.8}, r"p_stay, p_next, p_skip must sum to 1, got 0.8, 0.225, 0.075"),
        ({"p_stay": 1.2, "p_next": -0.2, "p_skip": 0.0}, r"parameter 'p_stay' must be a number in \[0, 1\], got 1.2"),
        ({"p_match": 1.0}, r"parameter 'p_match' must be a number in \(0, 1\), got 1.0"),
        ({"p_match": 0.0}, r"parameter 'p_match' must be a number in \(0, 1\), got 0.0"),
        ({"p_match": "abc"}, r"parameter 'p_match' must be a number in \(0, 1\), got 'abc'"),
    ],
)
def test_invalid_probabilities_are_rejected(params, message):
    with pytest.raises(DataError, match=message):
        HMMFilter(FITTED, **params)


class _SoftOutputs:
    """A recognizer whose probability vectors favour null everywhere (the summed classes outside the task)."""

    soft, label, key = True, "fake", ("recognizer", "fake", True)

    def covers(self, trial):
        return True

    def observations(self, trial):
        vectors = np.full((20, TASK.n_actions), 0.2 / (TASK.n_actions - 1))
        vectors[:, 0] = 0.8
        return vectors


def test_soft_input_is_divided_by_the_recognizers_class_prior_measured_on_training_trials():
    from stagetrack.trial import make_trial

    trials = [make_trial(TASK, f"t{i}", np.repeat(TASK.step_actions, 2)[:20], fps=TASK.fps) for i in range(3)]
    source = _SoftOutputs()
    assert HMMFilter.input_key(source) == source.key and HMMFilter.input_key(None) is None
    tracker = HMMFilter(FITTED).fit(trials, source=source)
    expected_prior = (np.sum([source.observations(t).sum(axis=0) for t in trials], axis=0) + 1) / (60 + TASK.n_actions)
    np.testing.assert_allclose(tracker.class_prior_, expected_prior)
    q = np.full(TASK.n_actions, 0.5 / (TASK.n_actions - 1))
    q[0] = 0.5
    tracker.update(q)
    tracker.update(q)
    weights = q / expected_prior
    likelihood = tracker.model_.emissionprob_ @ (weights / weights.sum())
    expected = (tracker.model_.startprob_ * likelihood) @ tracker.model_.transmat_ * likelihood
    np.testing.assert_allclose(tracker.posterior_, expected / expected.sum())
    unfitted = HMMFilter(FITTED)
    unfitted.update(q)
    unfitted.update(q)
    assert not np.allclose(unfitted.posterior_, tracker.posterior_)
    # Null at 0.5 is less than the recognizer's usual 0.8: evidence against the null steps.
    assert weights.argmax() != 0


def test_viterbi_decodes_an_empty_trial_and_names_predict_for_estimates():
    viterbi = HMMViterbi(FITTED)
    assert viterbi.predict(np.zeros(0, np.int64)).shape == (0,)
    with pytest.raises(TypeError, match=r"call predict\(observations\)"):
        viterbi.predict_estimates(np.zeros(5, np.int64))


def test_a_negative_soft_observation_is_named_as_such():
    tracker = HMMFilter(FITTED)
    tracker.reset()
    vector = np.zeros(TASK.n_actions)
    vector[:2] = [-1.0, 2.0]
    with pytest.raises(DataError, match="negative"):
        tracker.update(vector)


def test_an_infinite_soft_observation_is_refused_once_every_step_has_some_mass():
    tracker = HMMFilter(FITTED)
    uniform = np.full(TASK.n_actions, 1.0 / TASK.n_actions)
    for _ in range(300):
        tracker.update(uniform)
    assert (tracker.posterior_ > 0).all()
    vector = uniform.copy()
    vector[0] = np.inf
    with pytest.raises(DataError, match="infinite"):
        tracker.update(vector)
    assert tracker.update(uniform) in range(TASK.n_steps)
