"""The trial LSTM: blocks of frames held causally, whole-trial training with early stopping, recognizer runs."""

import copy

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.durations import fit_durations  # noqa: E402
from stagetrack.errors import DataError  # noqa: E402
from stagetrack.metrics import macro_f1  # noqa: E402
from stagetrack.observations import RecognizerOutputs, SimulatedNoise, add_noise, simulated_input  # noqa: E402
from stagetrack.trackers.trial_lstm import VALIDATION_NOISE, TrialLSTM  # noqa: E402

TINY = {"hidden": 8, "fc": 8, "rate_hz": 2.5, "max_epochs": 6, "batch_size": 4, "lr": 1e-2, "eval_every": 1}


class Spy(RecognizerOutputs):
    """Recognizer outputs that remember which trials were read."""

    def observations(self, trial):
        self.read.add(trial.name)
        return super().observations(trial)


def recognizer(trials, soft: bool, name: str = "toy-har") -> Spy:
    """A recognizer that gets 20 % of the frames wrong, as top-1 indices or probability vectors."""
    rng = np.random.default_rng(3)
    outputs = {}
    for t in trials:
        top1 = add_noise(t.ideal_actions, t.task.n_actions, 0.2, rng)
        outputs[t.name] = 0.1 + 0.7 * np.eye(t.task.n_actions)[top1] if soft else top1
    spy = Spy(name, outputs, soft=soft)
    object.__setattr__(spy, "read", set())
    return spy


def test_one_network_serves_every_noise_level_and_each_recognizer_gets_its_own(nn_toy):
    _, trials = nn_toy
    assert TrialLSTM.input_key(SimulatedNoise(0.0, 0)) is None
    assert TrialLSTM.input_key(SimulatedNoise(0.5, 2)) is None
    hard, soft = recognizer(trials[:2], False), recognizer(trials[:2], True)
    assert TrialLSTM.input_key(hard) == ("recognizer", "toy-har", False)
    assert TrialLSTM.input_key(soft) == ("recognizer", "toy-har", True, "drop")


def test_the_estimate_changes_only_at_the_end_of_a_block_and_starts_in_step_0(nn_toy):
    task, trials = nn_toy
    # Without the early estimate, which may change the step inside a block.
    tracker = TrialLSTM(fit_durations(task, trials[:8]), **TINY, early_confidence=None).fit(trials[:8])
    assert tracker.block == 2  # 5 fps at 2.5 Hz
    observations = simulated_input(trials[40], 0.2, 0)
    steps = tracker.predict(observations)
    assert steps[0] == 0
    changes = np.flatnonzero(np.diff(steps)) + 1
    assert changes.size >= 3 and (changes % 2 == 1).all()  # frame 2k + 1 ends block k


def test_early_stopping_keeps_the_best_validation_score_of_the_online_tracker(nn_toy):
    task, trials = nn_toy
    train, validation = trials[:8], trials[44:]
    tracker = TrialLSTM(fit_durations(task, train), **TINY).fit(train, validation)
    record = tracker.validation_
    assert record["n_trials"] == 4 and record["input"].startswith("simulated noise")
    assert [e for e, _ in record["scores"]] == list(range(1, 7))
    assert tracker.best_epoch_ == record["best_epoch"] == max(record["scores"], key=lambda es: es[1])[0]
    # The score of the kept weights, computed over whole trials at once, is what the tracker does frame by frame.
    online = np.mean([macro_f1(t.steps, tracker.predict(simulated_input(t, level, 0))) for t in validation for level in VALIDATION_NOISE])
    assert online == pytest.approx(record["best_score"], abs=1e-3)


def test_without_validation_trials_it_trains_the_whole_budget(nn_toy):
    task, trials = nn_toy
    tracker = TrialLSTM(fit_durations(task, trials[:8]), **TINY).fit(trials[:8])
    # 8 real and 10 sampled trials, a batch of 4: 5 optimiser steps per epoch.
    assert len(tracker.history_) == 6 and tracker.steps_ == 30 and tracker.best_epoch_ is None
    assert tracker.validation_ is None


@pytest.mark.parametrize("soft", [False, True], ids=["top1", "probabilities"])
def test_a_recognizer_run_trains_on_the_recognizers_outputs_of_the_training_trials(soft, nn_toy):
    task, trials = nn_toy
    train, validation = trials[:8], trials[44:]
    source = recognizer(train + validation, soft)
    tracker = TrialLSTM(fit_durations(task, train), **TINY).fit(train + trials[8:12], validation, source=source)
    # Every training trial the recognizer covers is read (trials 8-11 have no outputs: simulated input only).
    assert {t.name for t in train} <= source.read and not {t.name for t in trials[8:12]} & source.read
    assert tracker.validation_["input"] == f"recognizer {source.label}"
    steps = tracker.predict(source.outputs[validation[0].name])
    assert steps.shape == (validation[0].n_frames,) and steps.max() < task.n_steps


def test_recognizer_outputs_change_the_training(nn_toy):
    task, trials = nn_toy
    train = trials[:8]
    fitted = fit_durations(task, train)
    plain = TrialLSTM(fitted, **TINY).fit(train)
    again = TrialLSTM(fitted, **TINY).fit(train, source=SimulatedNoise(0.3, 1))
    har = TrialLSTM(fitted, **TINY).fit(train, source=recognizer(train, False))
    assert torch.equal(plain.model_.out.weight, again.model_.out.weight)  # simulated noise: the source is not read
    assert not torch.equal(plain.model_.out.weight, har.model_.out.weight)


@pytest.mark.parametrize("soft", [False, True], ids=["top1", "probabilities"])
def test_sampled_trials_are_added_to_every_epoch_of_every_run(soft, nn_toy):
    task, trials = nn_toy
    train = trials[:8]
    source = recognizer(train, soft)
    fitted = fit_durations(task, train)
    for run in (source, SimulatedNoise(0.3, 0)):
        tracker = TrialLSTM(fitted, **TINY, sampled_trials=4).fit(train, source=run)
        # 8 trials a batch of 4 are 2 optimiser steps per epoch; 4 sampled trials add one more.
        assert tracker.steps_ == 6 * 3
        assert tracker.training_params(run)["sampled_trials"] == 4
    without = TrialLSTM(fitted, **TINY, sampled_trials=0)
    assert without.fit(train).steps_ == 6 * 2 and "sampled_trials" not in without.training_params(source)


@pytest.mark.parametrize("soft", [False, True], ids=["top1", "probabilities"])
def test_sampled_trials_change_the_network_of_a_recognizer_run_and_of_a_noise_run(soft, nn_toy):
    task, trials = nn_toy
    train = trials[:8]
    fitted = fit_durations(task, train)
    for run in (recognizer(train, soft), None):
        plain = TrialLSTM(fitted, **TINY, sampled_trials=0).fit(train, source=run)
        sampled = TrialLSTM(fitted, **TINY, sampled_trials=4).fit(train, source=run)
        assert not torch.equal(plain.model_.out.weight, sampled.model_.out.weight)


def test_a_noise_runs_sampled_trials_are_drawn_steps_with_simulated_noise(nn_toy):
    task, trials = nn_toy
    train = trials[:8]
    sample = TrialLSTM(fit_durations(task, train), **TINY)._trial_sampler(train, {})
    rng = np.random.default_rng(0)
    draws = [sample(rng) for _ in range(40)]
    assert len({len(steps) for steps, _ in draws}) > 1  # durations are drawn, not copied
    actions = np.asarray(task.step_actions)
    wrong = [float(np.mean(observed != actions[steps])) for steps, observed in draws]
    # Noise at a level from U(0, noise_max) per trial: some nearly clean, some far from it.
    assert min(wrong) < 0.1 and max(wrong) > 0.2


@pytest.mark.parametrize("bad", [-1, 2.5])
def test_a_bad_number_of_sampled_trials_is_one_clear_error(bad, nn_toy):
    task, trials = nn_toy
    with pytest.raises(DataError, match="trial-lstm: parameter 'sampled_trials' must be an integer >= 0"):
        TrialLSTM(fit_durations(task, trials[:8]), sampled_trials=bad)


def test_restarts_keep_the_network_with_the_best_validation_score(nn_toy):
    task, trials = nn_toy
    train, validation = trials[:8], trials[44:]
    fitted = fit_durations(task, train)
    single = TrialLSTM(fitted, **TINY).fit(train, validation)
    restarted = TrialLSTM(fitted, **TINY, restarts=3).fit(train, validation)
    scores = restarted.validation_["restart_scores"]
    # Restart 0 is the network trained without restarts; the others start from other seeds.
    assert len(scores) == 3 and scores[0] == pytest.approx(single.validation_["best_score"], abs=1e-3)
    assert restarted.validation_["best_score"] == pytest.approx(max(scores), abs=1e-3)
    # On this toy another seed beats restart 0, so the kept network is not the single one.
    assert max(scores) > scores[0]
    assert not torch.equal(single.model_.out.weight, restarted.model_.out.weight)
    assert "restart_scores" not in single.validation_


def test_restarts_need_validation_trials_and_enter_the_key_only_above_one(nn_toy):
    task, trials = nn_toy
    train = trials[:8]
    fitted = fit_durations(task, train)
    single = TrialLSTM(fitted, **TINY).fit(train)
    unvalidated = TrialLSTM(fitted, **TINY, restarts=3).fit(train)
    assert unvalidated.steps_ == single.steps_ == 30  # one network: nothing to choose by
    assert torch.equal(single.model_.out.weight, unvalidated.model_.out.weight)
    assert "restarts" not in single.training_params(SimulatedNoise(0.3, 0))
    assert TrialLSTM(fitted, **TINY, restarts=3).training_params(SimulatedNoise(0.3, 0))["restarts"] == 3


@pytest.mark.parametrize("bad", [0, 1.5])
def test_a_bad_number_of_restarts_is_one_clear_error(bad, nn_toy):
    task, trials = nn_toy
    with pytest.raises(DataError, match="trial-lstm: parameter 'restarts' must be an integer >= 1"):
        TrialLSTM(fit_durations(task, trials[:8]), restarts=bad)


def test_an_early_estimate_is_the_network_on_the_block_so_far_when_it_is_sure_enough(nn_toy):
    task, trials = nn_toy
    fitted = fit_durations(task, trials[:8])
    held = TrialLSTM(fitted, **TINY, early_confidence=None).fit(trials[:8])
    early = copy.deepcopy(held)
    early.early_confidence = 1e-6  # any step the network gives is sure enough
    observations = simulated_input(trials[40], 0.2, 0)
    held_steps, early_steps = held.predict(observations), early.predict(observations)
    ends = np.arange(len(observations)) % 2 == 1  # frame 2k + 1 ends block k
    np.testing.assert_array_equal(early_steps[ends], held_steps[ends])  # the blocks run the same
    # Inside block k: the network over blocks 0..k-1 and then the mean of block k so far (one frame).
    means = held._block_inputs(observations)
    with torch.inference_mode():
        for frame in np.flatnonzero(~ends)[:20]:
            k = frame // 2
            x = np.vstack([means[:k], np.eye(task.n_actions, dtype=np.float32)[observations[frame]][None]])
            assert early_steps[frame] == int(held.model_(torch.from_numpy(x)[None])[0, -1].argmax())
    assert (early_steps[~ends] != held_steps[~ends]).any()  # on this toy it moves on early somewhere


def test_early_confidence_only_changes_how_the_network_is_run(nn_toy, tmp_path):
    from stagetrack.nn.store import model_file

    task, trials = nn_toy
    fitted = fit_durations(task, trials[:8])
    tracker = TrialLSTM(fitted, **TINY, early_confidence=None).fit(trials[:8])
    source = SimulatedNoise(0.0, 0)
    early = TrialLSTM(fitted, **TINY, early_confidence=0.7)
    assert model_file(early, trials[:8], tmp_path, source) == model_file(tracker, trials[:8], tmp_path, source)
    loaded = TrialLSTM.load(tracker.save(tmp_path / "net.pt"), fitted, early_confidence=0.7)
    assert loaded.early_confidence == 0.7
    # Its state mid-block carries the last block's estimate: a tracker restored there goes on alike.
    observations = simulated_input(trials[40], 0.2, 0).tolist()
    loaded.reset()
    for o in observations[:11]:
        loaded.update(o)
    state = loaded.get_state()
    rest = [loaded.update(o) for o in observations[11:]]
    again = TrialLSTM.load(tmp_path / "net.pt", fitted, early_confidence=0.7)
    again.reset()
    again.set_state(state)
    assert [again.update(o) for o in observations[11:]] == rest


@pytest.mark.parametrize("bad", [0.0, 1.5, "None"])
def test_a_bad_early_confidence_is_one_clear_error(bad, nn_toy):
    task, trials = nn_toy
    with pytest.raises(DataError, match=r"trial-lstm: parameter 'early_confidence' must be null or a number in \(0, 1\]"):
        TrialLSTM(fit_durations(task, trials[:8]), early_confidence=bad)
