"""Where a served tracker comes from: fitted durations, a saved model (any class with ``load``), a start-up fit."""

import numpy as np
import pytest

from stagetrack.datasets import open_data
from stagetrack.durations import fit_durations
from stagetrack.live.config import TrackerSpec
from stagetrack.live.loading import build_tracker, build_trackers
from stagetrack.observations import simulated_input
from stagetrack.trackers import make_tracker


@pytest.mark.nn
def test_a_saved_network_is_loaded_through_its_class_load(nn_toy, tmp_path):
    pytest.importorskip("torch")
    task, trials = nn_toy
    fitted = fit_durations(task, trials[:40])
    fitted.save(tmp_path / "fitted.json")
    trained = make_tracker("task-lstm", fitted, hidden=8, fc=8, epochs=1, window_s=4.0).fit(trials[:8])
    path = trained.save(tmp_path / "toy.pt")
    served = build_tracker(TrackerSpec(method="task-lstm", model=path, fitted=tmp_path / "fitted.json"))
    observations = simulated_input(trials[45], 0.1, 0)
    assert np.array_equal(served.predict(observations), trained.predict(observations))


@pytest.mark.realdata
def test_a_start_up_fit_leaves_out_the_excluded_trials(shared_data):
    trials = open_data(shared_data).trials()
    side = [t for t in trials if t.task.name == "lack_side_table"]
    spec = TrackerSpec(method="baseline-prob", task="lack_side_table", train_data=shared_data, exclude=(side[0].name,))
    served = build_trackers({"a": spec, "b": spec})
    expected = make_tracker("baseline-prob", fit_durations(side[0].task, side[1:]))
    assert served["a"].fitted.mean_s == expected.fitted.mean_s and served["a"] is not served["b"]
    assert side[0].name not in served["a"].fitted.trained_on
