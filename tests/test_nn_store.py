"""Saved models by key: the key follows what the training depends on; load_or_fit trains once."""

import json

import numpy as np
import pytest

pytestmark = pytest.mark.nn
torch = pytest.importorskip("torch")

from stagetrack.durations import fit_durations  # noqa: E402
from stagetrack.nn.store import code_digest, load_or_fit, model_file, model_key, model_path, sidecar_path, trial_fingerprint  # noqa: E402
from stagetrack.observations import RecognizerOutputs, SimulatedNoise  # noqa: E402
from stagetrack.trackers import make_tracker  # noqa: E402
from stagetrack.trial import make_trial  # noqa: E402

TINY = {
    "task-lstm": {"hidden": 8, "fc": 8, "epochs": 1, "min_steps": 0, "window_s": 4.0},
    "action-lstm": {"hidden": 8, "fc": 8, "epochs": 1, "min_steps": 0, "window_s": 4.0, "wait_s": 0.0},
    "trial-lstm": {"hidden": 8, "fc": 8, "max_epochs": 1, "rate_hz": 2.5},
}
#: A setting of how each network is run, other than its default: the saved network serves it.
INFERENCE = {
    "task-lstm": {"inference": "window"},
    "action-lstm": {"inference": "window"},
    "trial-lstm": {"early_confidence": None},
}


def test_the_key_ignores_trial_order_and_follows_everything_else():
    key = model_key("task-lstm", "toy", ["b", "a"], {"epochs": 15})
    assert key == model_key("task-lstm", "toy", ["a", "b"], {"epochs": 15})
    assert len(key) == 16
    others = [
        model_key("action-lstm", "toy", ["a", "b"], {"epochs": 15}),
        model_key("task-lstm", "other", ["a", "b"], {"epochs": 15}),
        model_key("task-lstm", "toy", ["a"], {"epochs": 15}),
        model_key("task-lstm", "toy", ["a", "b"], {"epochs": 16}),
    ]
    assert key not in others and len(set(others)) == 4


def test_paths_name_the_method_and_the_task(tmp_path):
    path = model_path(tmp_path, "task-lstm", "toy", "0123")
    assert path == tmp_path / "task-lstm__toy__0123.pt"
    assert sidecar_path(path) == tmp_path / "task-lstm__toy__0123.json"


@pytest.mark.parametrize("method", list(TINY))
def test_load_or_fit_trains_and_saves_once_then_loads(method, nn_toy, tmp_path, monkeypatch):
    task, trials = nn_toy
    train, validation, observations = trials[:6], trials[44:], trials[40].ideal_actions
    fitted = fit_durations(task, train)
    tiny = TINY[method]
    first = load_or_fit(make_tracker(method, fitted, **tiny), train, tmp_path, validation=validation, split_seed=2)
    saved = sorted(tmp_path.glob("*.pt"))
    assert len(saved) == 1 and saved[0].name.startswith(f"{method}__toy_nn__")
    description = json.loads(sidecar_path(saved[0]).read_text())
    assert description["split_seed"] == 2 and description["validation"]["n_trials"] == 4

    def no_training(self, *args, **kwargs):
        raise AssertionError("load_or_fit trained although a matching model was saved")

    monkeypatch.setattr(type(first), "fit", no_training)
    settings = INFERENCE.get(method, {})
    again = load_or_fit(make_tracker(method, fitted, **settings, **tiny), train[::-1], tmp_path)
    assert again.inference_settings() == settings  # the caller's inference settings, the saved network
    assert torch.equal(again.model_.out.weight, first.model_.out.weight)
    for name in settings:
        setattr(again, name, first.inference_settings()[name])
    np.testing.assert_array_equal(again.predict(observations), first.predict(observations))
    monkeypatch.undo()

    budget = "max_epochs" if method == "trial-lstm" else "epochs"
    retrained = load_or_fit(make_tracker(method, fitted, **(tiny | {budget: 2})), train, tmp_path)
    assert len(retrained.history_) == 2 and len(list(tmp_path.glob("*.pt"))) == 2


def test_a_network_fitted_on_a_recognizers_outputs_is_kept_apart_from_the_noise_network(nn_toy, tmp_path):
    task, trials = nn_toy
    train = trials[:6]
    fitted = fit_durations(task, train)
    outputs = RecognizerOutputs("toy-har", {t.name: t.ideal_actions for t in train})
    for source in (SimulatedNoise(0.0, 0), SimulatedNoise(0.5, 1), outputs, outputs):
        load_or_fit(make_tracker("trial-lstm", fitted, **TINY["trial-lstm"]), train, tmp_path, source=source)
    saved = sorted(tmp_path.glob("*.json"))
    assert len(saved) == 2  # one for every noise level, one for the recognizer
    inputs = sorted(str(json.loads(p.read_text())["input"]) for p in saved)
    assert inputs == ["('recognizer', 'toy-har', False)", "None"]


def test_a_change_of_labels_is_a_change_of_training_data(nn_toy):
    task, trials = nn_toy
    relabelled = make_trial(task, trials[0].name, trials[0].actions[::-1].copy(), task.fps)
    assert trial_fingerprint(relabelled) != trial_fingerprint(trials[0])
    assert trial_fingerprint(trials[0]) == trial_fingerprint(make_trial(task, trials[0].name, trials[0].actions, task.fps))


def test_the_code_digest_follows_the_code_but_not_its_comments(tmp_path, monkeypatch):
    from stagetrack.nn.store import _digest

    monkeypatch.syspath_prepend(str(tmp_path))
    module = tmp_path / "digested.py"

    def digest_of(source: str) -> str:
        module.write_text(source)
        _digest.cache_clear()  # the digest of a module is computed once per process
        return code_digest(["digested"])

    plain = digest_of("def f(x):\n    return x + 1\n")
    assert digest_of("# why it adds one\ndef f(x):  # the step after x\n\n    return x + 1\n") == plain
    assert digest_of("def f(x):\n    return x + 2\n") != plain
    assert code_digest(["digested", "stagetrack.splits"]) == code_digest(["stagetrack.splits", "digested"])


def test_a_change_of_training_code_is_a_new_model(nn_toy, tmp_path, monkeypatch):
    task, trials = nn_toy
    tracker = make_tracker("trial-lstm", fit_durations(task, trials[:6]), **TINY["trial-lstm"])
    before, _ = model_file(tracker, trials[:6], tmp_path)
    monkeypatch.setattr(type(tracker), "training_modules", (*type(tracker).training_modules, "stagetrack.splits"))
    after, _ = model_file(tracker, trials[:6], tmp_path)
    assert after != before


@pytest.mark.nn
def test_the_networks_of_the_synthetic_default_are_shipped_and_current():
    """The shipped networks are exactly those `stagetrack reproduce` would train with this code and these parameters."""
    from stagetrack.config import load_config
    from stagetrack.experiments import _fit_groups, input_conditions, load_trials
    from stagetrack.nn.store import SHIPPED_MODELS, model_file
    from stagetrack.splits import split_tasks
    from stagetrack.trackers import make_tracker

    config = load_config(None, kind="noise")
    trials, _ = load_trials(config)
    splits = {seed: split_tasks(trials, config.split, seed) for seed in range(config.split_seeds)}
    wanted = set()
    for group in _fit_groups(config, splits, input_conditions(config, None, trials, [])):
        for fit in group.fits if group.trains_network else ():
            tracker = make_tracker(fit.method, group.durations[fit.task], **config.method_params.get(fit.method, {}))
            path, _ = model_file(tracker, group.train, SHIPPED_MODELS, fit.source)
            wanted |= {path.name, path.with_suffix(".json").name}
    shipped = {p.name for p in SHIPPED_MODELS.iterdir()} if SHIPPED_MODELS.exists() else set()
    assert wanted and shipped == wanted, "rerun: stagetrack reproduce --models src/stagetrack/builtin/models"
